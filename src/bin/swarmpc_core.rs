//! Pure-Rust command line for the core (no Python): `swarmpc-core validate FILE`.
//! The user-facing CLI is the Python console script `swarmpc`.

use std::process::ExitCode;

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().collect();
    match args.get(1).map(String::as_str) {
        Some("validate") if args.len() == 3 => match swarmpc::Scenario::from_path(std::path::Path::new(&args[2])) {
            Ok(s) => {
                println!(
                    "valid: {} agents, {} obstacles, neighbours {:?}",
                    s.n_agents(),
                    s.obstacles.len(),
                    s.neighbours
                );
                ExitCode::SUCCESS
            }
            Err(e) => {
                eprintln!("{e}");
                ExitCode::from(2)
            }
        },
        _ => {
            eprintln!("usage: swarmpc-core validate CONFIG.json");
            ExitCode::from(2)
        }
    }
}
