//! Comparison figures and a self-contained HTML report for run directories.
//!
//! Not implemented yet: the figures (pursuit strain bands, saccades, innervation maps,
//! SOP deviations, fit convergence and correlations) and the HTML page are specified in
//! issue #7, which depends on the experiment runners (#5) and the fitter (#6). This crate
//! exists so that the workspace has its final shape; it exports nothing.
