//! A runner for the subset of ROS 2 YAML launch files the suite uses, so the same file works
//! with `ros2 launch` and with `rlshap launch` (no ROS install):
//!
//! ```yaml
//! launch:
//!   - arg: {name: mode, default: lockstep, description: "..."}
//!   - executable:
//!       cmd: sim_node --mode $(var mode)
//!       name: sim_node
//!       output: screen
//!       on_exit: shutdown          # its exit ends the launch (episode end)
//!       sigterm_timeout: "10"      # seconds between SIGINT and SIGTERM on shutdown
//!       env: [{name: RUST_LOG, value: info}]
//! ```

mod file;
mod run;

pub use file::{parse, Action, Executable, LaunchArg, LaunchError, LaunchFile};
pub use run::{run, RunOptions, RunReport};
