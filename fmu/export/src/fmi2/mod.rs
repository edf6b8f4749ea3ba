//! The FMI 2.0 Co-Simulation front-end of the export layer: the C ABI (`export`, with the
//! `export_fmu!` macro and the `describe` entry point), modelDescription.xml 2.0 and the
//! documentation page (`description`), the importer's logger (`logger`) and resource URIs
//! (`uri`). The model, its declaration and the instance's state machine (`crate::model`,
//! `crate::variable`, `crate::instance`) know nothing of FMI 2.0's C types; an FMI 3.0
//! front-end is a sibling of this module.
pub mod description;
pub mod export;
pub mod logger;
pub mod uri;
