//! ROS 2 YAML launch files without ROS: the same parsing rules as Jazzy's launch
//! (`launch_yaml`: typed attributes, `$(var)`/`$(env)` substitutions, command lines
//! split with shlex between substitutions), and a runner that starts every process in its own
//! process group watched by a guard process, so that no child outlives the launch:
//!
//! ```yaml
//! launch:
//!   - arg: {name: mode, default: lockstep, description: "..."}
//!   - executable:
//!       cmd: sim_node --mode $(var mode)
//!       name: sim_node
//!       output: screen
//!       on_exit: shutdown          # its exit ends the launch (episode end)
//!       sigterm_timeout: 10.0      # seconds between SIGINT and SIGTERM on shutdown (a float)
//!       env: [{name: RUST_LOG, value: info}]
//! ```

mod file;
pub mod guard;
mod run;
mod subst;
mod yaml;

pub use file::{
    parse, parse_with_env, shell_quote, Action, Executable, LaunchArg, LaunchError, LaunchFile,
    MAX_TIMEOUT_S,
};
pub use run::{run, RunOptions, RunReport};
pub use yaml::Pos;
