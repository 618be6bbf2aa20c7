//! aifnav-agent
