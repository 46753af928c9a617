//! # geometry: the valve geometry pipeline (paper §2.1)
//!
//! Everything between an aortic root and analysis-ready NURBS. This first layer is the
//! idealized default root ([`root`]): an analytic, slightly asymmetric tricuspid root, its
//! quadratic NURBS lumen surface, and the nine key points the parametric leaflets attach to.
#![deny(missing_docs)]

pub mod design;
pub mod export;
pub mod fit;
pub mod iges;
pub mod leaflets;
pub mod metrics;
pub mod picture;
pub mod root;
pub mod volume;
pub mod wall;

/// Errors of the geometry pipeline; each names the parameter or entity at fault.
#[derive(Debug, thiserror::Error)]
pub enum GeometryError {
    /// A parameter out of range (the field is named).
    #[error("geometry parameter `{field}`: {detail}")]
    Parameter {
        /// The case field.
        field: String,
        /// What is wrong.
        detail: String,
    },
    /// A file that cannot be written or read.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// The cause.
        source: std::io::Error,
    },
    /// A failure of the spline core.
    #[error(transparent)]
    Iga(#[from] iga::IgaError),
}

impl GeometryError {
    pub(crate) fn param(field: &str, detail: String) -> Self {
        Self::Parameter {
            field: field.to_string(),
            detail,
        }
    }
}
