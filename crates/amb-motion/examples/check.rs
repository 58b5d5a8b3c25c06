//! `cargo run --example check -- MOTION PLATFORM`: `amb motion check`
//! without the CLI (exit 0 feasible, 2 infeasible, 1 error).
fn main() {
    let a: Vec<String> = std::env::args().collect();
    match amb_config::platform::check_files(a[1].as_ref(), a[2].as_ref()) {
        Ok(report) => {
            println!("{}", report.to_json());
            std::process::exit(if report.feasible() { 0 } else { 2 })
        }
        Err(e) => {
            eprintln!("error: {e}");
            std::process::exit(1)
        }
    }
}
