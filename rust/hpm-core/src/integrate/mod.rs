//! The integrator: Störmer–Verlet for systems without constraints, RATTLE (paper §2(4))
//! for systems with them, and Yoshida's fourth-order composition of either. It knows
//! nothing of water or rubber: it moves a [`ConstrainedSystem`](crate::system::ConstrainedSystem)
//! and asks the [`constraint`](crate::constraint) solver for `A x = b`.
//!
//! One RATTLE stage of step `h`, with `F = −∇U`, `A(q) = G(q) M⁻¹ G(q)ᵀ`
//! ([`stage`] names each part):
//! 1. `p* = pⁿ + h/2 F(qⁿ)`, `q* = qⁿ + h M⁻¹ p*`;
//! 2. Newton–Raphson for `λ^{n+1/2}`: `g(q* − h²/2 M⁻¹ G(qⁿ)ᵀ λ) = 0` with the Newton
//!    matrix `h²/2 A(qⁿ)` (a quasi-Newton: the exact Jacobian `G(q^{n+1}) M⁻¹ G(qⁿ)ᵀ`
//!    differs by O(h) and is used once the iteration is slow), Anderson-mixed
//!    ([`position`]);
//! 3. `p^{n+1/2} = p* − h/2 G(qⁿ)ᵀ λ^{n+1/2}`, `q^{n+1}` from the last Newton iterate;
//! 4. the momentum projection: `λ^{n+1}` such that `G(q^{n+1}) M⁻¹ p^{n+1} = 0` with
//!    `p^{n+1} = p^{n+1/2} + h/2 F(q^{n+1}) − h/2 G(q^{n+1})ᵀ λ^{n+1}` ([`projection`]).
//!
//! Without constraints steps 2 and 4 vanish and the stage is Störmer–Verlet. Everything
//! is computed into the [`workspace`] and committed only when the stage succeeded. The
//! files: [`engine`] (the engine and its set-up), [`step`] (steps and compositions),
//! [`stage`] (one stage's sequence), [`position`], [`projection`], [`active_set`] (the
//! one active-set rule of both), [`factor_policy`] (the one place that decides when to
//! factorise), [`checkpoint`], [`accessors`], [`options`].

pub mod accessors;
mod active_set;
pub mod checkpoint;
pub mod engine;
mod factor_policy;
pub mod options;
mod position;
mod projection;
mod stage;
pub mod step;
mod workspace;
