//! Geometry: cell-list neighbour search and the nested-dissection ordering of the factor.

pub mod neighbors;
pub mod ordering;
