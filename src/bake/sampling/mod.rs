//! Where the bake's samples come from: bundle directions (a reproducible, stratified line
//! sequence, [`directions`]) and, with a varying environment map, their importance sampling
//! by the map (the paper's eq. 2, [`environment`]).

pub mod directions;
pub mod environment;

pub use directions::{Direction, Sampler};
pub use environment::LineDistribution;
