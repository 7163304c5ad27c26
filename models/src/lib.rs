//! The models of Anguilla, built on its graph: fixed benchmark workloads (`bench`), and later
//! geometry, structure, fluid, the eel co-design and measured-data assimilation.
#![warn(missing_docs)]
