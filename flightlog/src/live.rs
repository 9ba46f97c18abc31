//! placeholder
#[derive(Debug, Clone, Copy, Default)]
pub struct LiveStats;
pub struct LiveServer;
