//! aifnav-env
