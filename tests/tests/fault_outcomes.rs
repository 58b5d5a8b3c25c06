//! Determinism of outcomes: every fault example of docs/faults.md that
//! runs on this host gives the same outcome three times in a row while a
//! CPU-heavy job runs beside it. The outcome is what a user reads first:
//! the exit code, levitated, touchdown, relevitated, whether the watchdog
//! tripped, and each fault's `detected`; never a timing figure. In a
//! real-time run whether a restarted controller lifts the rotor again
//! depends on how fast the machine starts it (docs/faults.md says so), so
//! there `relevitated` and the restart's `detected` are not compared.
use std::process::{Child, Command, Stdio};

use amb_integration_tests::{bin_dir, root, serial};
use serde_json::Value;

/// A busy loop on one core for as long as it lives.
struct Burner(Child);

impl Burner {
    fn start() -> Self {
        Burner(
            Command::new("sh")
                .args(["-c", "while :; do :; done"])
                .stdout(Stdio::null())
                .spawn()
                .unwrap(),
        )
    }
}

impl Drop for Burner {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// The `amb hil ... --fault ...` examples of docs/faults.md that run on
/// the host (the guest's and the refused ones excluded), as argument lists.
fn examples() -> Vec<Vec<String>> {
    let text = std::fs::read_to_string(root().join("docs/faults.md")).unwrap();
    text.lines()
        .filter(|l| l.starts_with("target/release/amb hil ") && l.contains("--fault"))
        .filter(|l| !l.contains("# exit 2"))
        .map(|l| {
            let cmd = l.split("  #").next().unwrap();
            cmd.split_whitespace().skip(1).map(str::to_string).collect()
        })
        .collect()
}

fn outcome(args: &[String]) -> String {
    let realtime = args.iter().any(|a| a == "realtime");
    let out = Command::new(bin_dir().join("amb"))
        .args(args)
        .current_dir(root())
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    let v: Value = stdout
        .lines()
        .rev()
        .find(|l| l.starts_with('{'))
        .map_or(Value::Null, |l| serde_json::from_str(l).unwrap());
    let detected: Vec<String> = v["faults"]
        .as_array()
        .map(|a| {
            a.iter()
                .filter(|f| !(realtime && f["kind"] == "restart-ctrl"))
                .map(|f| format!("{}={}", f["kind"], f["detected"]))
                .collect()
        })
        .unwrap_or_default();
    format!(
        "exit {:?}, levitated {}, touchdown {}, relevitated {}, tripped {}, detected [{}]",
        out.status.code(),
        v["levitated"],
        v["touchdown"],
        if realtime {
            Value::from("(timing)")
        } else {
            v["relevitated"].clone()
        },
        v["watchdog_trips"].as_u64().is_some_and(|n| n > 0),
        detected.join(", ")
    )
}

#[test]
fn every_fault_example_of_the_docs_gives_one_outcome_three_times_under_cpu_load() {
    let _serial = serial();
    let ex = examples();
    assert!(
        ex.len() >= 3,
        "fault examples found in docs/faults.md: {ex:?}"
    );
    let _burn = Burner::start();
    for args in ex {
        let first = outcome(&args);
        for round in 1..3 {
            let again = outcome(&args);
            assert_eq!(again, first, "round {round} of amb {}", args.join(" "));
        }
        eprintln!("amb {}: {first} (3 times)", args.join(" "));
    }
}
