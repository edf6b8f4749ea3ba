//! The plants and body models built from the parts: the paper's elbow ([`elbow`]) and its
//! N-muscle generalisation ([`single_joint`], with the hinge joint), the musculoskeletal-
//! exoskeletal arm read from TOML ([`arm`]), McKibben pneumatic actuators ([`pneumatic`]), and
//! OpenSim 4 models with OpenSim's path geometry ([`opensim`]), and either of the last two as a
//! body with its free coordinates chosen ([`musculoskeletal`]); the forward-dynamic arm that such a
//! body makes with its segment tree ([`multibody`]) and Thelen muscles ([`arm_plant`]).
pub mod arm;
pub mod arm_plant;
pub mod elbow;
pub mod multibody;
pub mod musculoskeletal;
pub mod opensim;
pub mod path_surrogate;
pub mod pneumatic;
pub mod single_joint;
