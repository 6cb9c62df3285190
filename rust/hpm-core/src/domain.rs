//! The simulation box: periodic along any subset of axes, open along the others.

use crate::error::{invalid, Result};
use crate::math::Vector;

/// Axis-aligned box `[lo, hi)`. Along periodic axes positions are wrapped into it and
/// distances use the minimum image; along open axes the bounds are not used.
#[derive(Clone, Debug)]
pub struct Domain<const D: usize> {
    pub lo: Vector<D>,
    pub hi: Vector<D>,
    pub periodic: [bool; D],
}

impl<const D: usize> Domain<D> {
    /// A box; along periodic axes `hi > lo` is required.
    pub fn new(lo: Vector<D>, hi: Vector<D>, periodic: [bool; D]) -> Result<Self> {
        for a in 0..D {
            if periodic[a] && !(lo[a].is_finite() && hi[a].is_finite() && hi[a] > lo[a]) {
                return invalid(format!(
                    "periodic axis {a} needs finite box bounds with hi > lo, got [{}, {}]",
                    lo[a], hi[a]
                ));
            }
        }
        Ok(Self { lo, hi, periodic })
    }

    /// A box with no periodic axis.
    pub fn open() -> Self {
        Self {
            lo: Vector::<D>::zeros(),
            hi: Vector::<D>::zeros(),
            periodic: [false; D],
        }
    }

    /// Box edge lengths.
    pub fn length(&self) -> Vector<D> {
        self.hi - self.lo
    }

    /// Minimum-image form of a difference vector.
    ///
    /// Components within half a box length are returned as they are (the common case of
    /// a pair inside the box, with no division or rounding call); the others are shifted
    /// by the nearest multiple of the length. Both give the same result except for a
    /// component of exactly half the length, which is then kept rather than flipped in
    /// sign: the two images are equally near.
    #[inline]
    pub fn min_image(&self, mut d: Vector<D>) -> Vector<D> {
        for a in 0..D {
            if self.periodic[a] {
                let l = self.hi[a] - self.lo[a];
                if d[a].abs() > 0.5 * l {
                    d[a] -= l * (d[a] / l).round();
                }
            }
        }
        d
    }

    /// Wraps a position into the box along periodic axes.
    #[inline]
    pub fn wrap(&self, mut q: Vector<D>) -> Vector<D> {
        for a in 0..D {
            if self.periodic[a] {
                let l = self.hi[a] - self.lo[a];
                let mut x = q[a] - self.lo[a];
                x -= l * (x / l).floor();
                // floor can round to exactly l for tiny negative x.
                if x >= l {
                    x -= l;
                }
                q[a] = self.lo[a] + x;
            }
        }
        q
    }

    /// Whether `q` lies in the box along every periodic axis.
    pub fn contains_periodic(&self, q: &Vector<D>) -> bool {
        (0..D).all(|a| !self.periodic[a] || (q[a] >= self.lo[a] && q[a] < self.hi[a]))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn min_image_and_wrap() {
        let d = Domain::<2>::new(
            Vector::<2>::new(-1.0, -1.0),
            Vector::<2>::new(1.0, 1.0),
            [true, false],
        )
        .unwrap();
        let m = d.min_image(Vector::<2>::new(1.9, 1.9));
        assert!((m[0] + 0.1).abs() < 1e-12 && m[1] == 1.9);
        // The same as the nearest multiple of the length, away from exactly half of it.
        for t in -300..=300 {
            let x = 0.01 * t as f64 + 1e-3;
            let m = d.min_image(Vector::<2>::new(x, x));
            assert_eq!(m[0], x - 2.0 * (x / 2.0).round(), "x = {x}");
            assert_eq!(m[1], x);
        }
        let w = d.wrap(Vector::<2>::new(1.25, 5.0));
        assert!((w[0] + 0.75).abs() < 1e-12 && w[1] == 5.0);
        let w = d.wrap(Vector::<2>::new(-1e-18, 0.0));
        assert!(d.contains_periodic(&w));
        assert!(
            Domain::<2>::new(Vector::<2>::zeros(), Vector::<2>::zeros(), [true, false]).is_err()
        );
    }
}
