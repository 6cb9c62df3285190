//! The fronts: a system under the engine, built from the user's input with the run's
//! parameters, siblings for the fluid ([`fluid::Simulation`]) and the elastic bodies
//! ([`elastic::ElasticSimulation`]). A front keeps what the system does not: the
//! parameters as given and the user's particle order.

pub mod elastic;
pub mod fluid;
