//! Sweeps: values, shards, deterministic files, merge and its errors.
mod lorenz;

use std::path::{Path, PathBuf};

use amb_dynamics::{
    merge, merge_files, run_sweep, MotionKind, Shard, SweepError, SweepFile, SweepPoint, SweepSpec,
};
use serde_json::json;

fn spec() -> SweepSpec {
    SweepSpec {
        param: "rho".into(),
        from: 24.0,
        to: 30.0,
        steps: 8,
    }
}

fn lorenz_point(i: usize, v: f64) -> Result<SweepPoint, String> {
    lorenz::point(i, v, [100, 50, 200])
}

fn context() -> serde_json::Value {
    json!({"system": "lorenz", "coord": "x", "sigma": 10.0, "beta": 8.0 / 3.0})
}

fn tmpdir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("amb-dyn-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn whole(threads: usize) -> SweepFile {
    let pts = run_sweep(&spec(), None, threads, false, lorenz_point).unwrap();
    SweepFile::new(spec(), context(), None, pts)
}

fn shard_file(i: usize, n: usize, dir: &Path) -> PathBuf {
    let s = Shard::new(i, n).unwrap();
    let pts = run_sweep(&spec(), Some(s), 2, false, lorenz_point).unwrap();
    let p = dir.join(format!("shard-{i}.json"));
    SweepFile::new(spec(), context(), Some(s), pts)
        .write(&p)
        .unwrap();
    p
}

#[test]
fn values_follow_the_one_formula() {
    let s = spec();
    assert_eq!(s.value(0), 24.0);
    assert_eq!(s.value(7), 24.0 + 6.0 * 7.0 / 7.0);
    assert_eq!(s.value(3), 24.0 + (30.0 - 24.0) * 3.0 / 7.0);
    let one = SweepSpec { steps: 1, ..spec() };
    assert_eq!(one.values(), vec![24.0]);
    for bad in [
        SweepSpec { steps: 0, ..spec() },
        SweepSpec {
            from: f64::NAN,
            ..spec()
        },
        SweepSpec {
            param: " ".into(),
            ..spec()
        },
    ] {
        assert!(
            matches!(bad.validate(), Err(SweepError::Spec(_))),
            "{bad:?}"
        );
    }
}

#[test]
fn whole_run_is_the_same_bytes_on_any_thread_count_and_classifies() {
    let a = whole(1).to_bytes().unwrap();
    let b = whole(3).to_bytes().unwrap();
    assert_eq!(a, b);
    let text = String::from_utf8(a).unwrap();
    assert!(text.starts_with(
        "{\"format\":\"amb-sweep/1\",\"spec\":{\"param\":\"rho\",\"from\":24.0,\"to\":30.0,\"steps\":8},\"context\":{"
    ));
    assert!(text.contains(",\"shard\":null,\"points\":[\n{\"index\":0,"));
    assert!(text.ends_with("}\n]}\n"));
    assert_eq!(text.lines().count(), 1 + 8 + 1);
    // rho = 30 is chaotic.
    let f = whole(2);
    assert_eq!(
        f.points[7].kind,
        Some(MotionKind::Chaotic),
        "{:?}",
        f.points[7]
    );
    // Round trip: parse and write again, same bytes.
    let again = SweepFile::from_bytes(text.as_bytes(), Path::new("x")).unwrap();
    assert_eq!(again.to_bytes().unwrap(), text.as_bytes());
}

#[test]
fn four_shards_merged_equal_the_whole_run_byte_for_byte() {
    let dir = tmpdir("merge");
    let paths: Vec<PathBuf> = (0..4).map(|i| shard_file(i, 4, &dir)).collect();
    // Any order of the shard files.
    let mut rev = paths.clone();
    rev.reverse();
    let merged = merge_files(&rev).unwrap();
    let out = dir.join("merged.json");
    merged.write(&out).unwrap();
    let whole_bytes = whole(2).to_bytes().unwrap();
    assert_eq!(std::fs::read(&out).unwrap(), whole_bytes);
    // Shard 1/4 holds indices 1 and 5 (round-robin).
    let s1 = SweepFile::read(&paths[1]).unwrap();
    assert_eq!(
        s1.points.iter().map(|p| p.index).collect::<Vec<_>>(),
        vec![1, 5]
    );
    // No temporary files left behind.
    let names: Vec<String> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert!(names.iter().all(|n| !n.contains(".tmp-")), "{names:?}");
    let _ = std::fs::remove_dir_all(&dir);
}

fn read_all(paths: &[PathBuf]) -> Vec<(String, SweepFile)> {
    paths
        .iter()
        .map(|p| (p.display().to_string(), SweepFile::read(p).unwrap()))
        .collect()
}

/// A shard file read back: (path, contents).
type ShardFile = (String, SweepFile);

#[test]
fn merge_errors_name_the_problem() {
    let dir = tmpdir("merge-errors");
    let paths: Vec<PathBuf> = (0..4).map(|i| shard_file(i, 4, &dir)).collect();
    // The merge error of the shard files `picks` (indices into `paths`).
    let merge_picked = |picks: &[usize]| {
        let picked: Vec<PathBuf> = picks.iter().map(|&i| paths[i].clone()).collect();
        merge(&read_all(&picked)).unwrap_err()
    };
    // The merge error, as text, of all shard files after `edit`.
    let merge_edited = |edit: &dyn Fn(&mut [ShardFile])| {
        let mut files = read_all(&paths);
        edit(&mut files);
        merge(&files).unwrap_err().to_string()
    };

    // A missing shard: its indices and the shard are named.
    let e = merge_picked(&[0, 1, 3]);
    let m = e.to_string();
    assert!(e.is_input_error());
    assert!(
        m.contains("missing: index 2, 6") && m.contains("2/4"),
        "{m}"
    );

    // A duplicate shard file.
    let e = merge_picked(&[0, 1, 1]);
    let m = e.to_string();
    assert!(
        m.contains("shard 1/4 is given twice") && m.contains("shard-1.json"),
        "{m}"
    );

    // Mismatched specs.
    let m = merge_edited(&|files| {
        files[2].1.spec.to = 31.0;
    });
    assert!(
        m.contains("shard-2.json has spec") && m.contains("different sweeps"),
        "{m}"
    );

    // Mismatched context.
    let m = merge_edited(&|files| {
        files[3].1.context = json!({"system": "lorenz", "coord": "z"});
    });
    assert!(m.contains("shard-3.json has context"), "{m}");

    // Mismatched shard counts.
    let odd = dir.join("other.json");
    let s = Shard::new(1, 3).unwrap();
    let pts = run_sweep(&spec(), Some(s), 1, false, lorenz_point).unwrap();
    SweepFile::new(spec(), context(), Some(s), pts)
        .write(&odd)
        .unwrap();
    let m = merge(&read_all(&[paths[0].clone(), odd]))
        .unwrap_err()
        .to_string();
    assert!(m.contains("shard counts differ"), "{m}");

    // A whole file is not a shard.
    let w = dir.join("whole.json");
    whole(1).write(&w).unwrap();
    let m = merge(&read_all(&[w])).unwrap_err().to_string();
    assert!(m.contains("not a shard file"), "{m}");

    // A point in the wrong shard, and an incomplete shard file.
    let m = merge_edited(&|files| {
        files[0].1.points[0].index = 1;
        files[0].1.points[0].value = spec().value(1);
    });
    assert!(m.contains("does not belong to shard 0/4"), "{m}");
    let m = merge_edited(&|files| {
        files[0].1.points.pop();
    });
    assert!(m.contains("index 4") && m.contains("incomplete"), "{m}");

    // Garbage and an unreadable file.
    let g = dir.join("garbage.json");
    std::fs::write(&g, "{\"format\":\"amb-sweep/1\"").unwrap();
    let e = merge_files(&[g]).unwrap_err();
    assert!(
        matches!(e, SweepError::Format { .. }) && e.to_string().contains("garbage.json"),
        "{e}"
    );
    let e = merge_files(&[dir.join("nope.json")]).unwrap_err();
    assert!(
        e.to_string().contains("nope.json") && e.to_string().contains("cannot read"),
        "{e}"
    );
    assert!(matches!(merge(&[]), Err(SweepError::Merge(_))));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn shard_parse_and_environment() {
    assert_eq!(Shard::parse("3/8").unwrap(), Shard { index: 3, count: 8 });
    assert_eq!(
        Shard::parse(" 0 / 1 ").unwrap(),
        Shard { index: 0, count: 1 }
    );
    for bad in ["8/8", "1/0", "x/2", "3", "-1/4", "1/2/3", ""] {
        let e = Shard::parse(bad).unwrap_err();
        assert!(e.to_string().contains("shard"), "{bad}: {e}");
    }
    let env = |vars: &'static [(&'static str, &'static str)]| {
        move |k: &str| {
            vars.iter()
                .find(|(n, _)| *n == k)
                .map(|(_, v)| v.to_string())
        }
    };
    assert_eq!(Shard::from_env_with(env(&[])).unwrap(), None);
    for (vars, index, count) in [
        (
            &[
                ("SLURM_ARRAY_TASK_ID", "5"),
                ("SLURM_ARRAY_TASK_MIN", "1"),
                ("SLURM_ARRAY_TASK_COUNT", "8"),
            ][..],
            4,
            8,
        ),
        (
            &[
                ("SLURM_ARRAY_TASK_ID", "3"),
                ("SLURM_ARRAY_TASK_COUNT", "4"),
            ][..],
            3,
            4,
        ),
        (
            &[("JOB_COMPLETION_INDEX", "2"), ("AMB_SHARD_COUNT", "6")][..],
            2,
            6,
        ),
        // SLURM wins over Kubernetes variables.
        (
            &[
                ("SLURM_ARRAY_TASK_ID", "0"),
                ("SLURM_ARRAY_TASK_COUNT", "2"),
                ("JOB_COMPLETION_INDEX", "1"),
                ("AMB_SHARD_COUNT", "2"),
            ][..],
            0,
            2,
        ),
    ] {
        let got = Shard::from_env_with(env(vars)).unwrap();
        assert_eq!(got, Some(Shard { index, count }), "{vars:?}");
    }
    for (vars, needle) in [
        (
            &[("JOB_COMPLETION_INDEX", "2")][..],
            "AMB_SHARD_COUNT is not",
        ),
        (
            &[("SLURM_ARRAY_TASK_ID", "2")][..],
            "SLURM_ARRAY_TASK_COUNT is not",
        ),
        (
            &[("JOB_COMPLETION_INDEX", "6"), ("AMB_SHARD_COUNT", "6")][..],
            "must be <",
        ),
        (
            // --array=0-15:2 gives 8 tasks with ids up to 14.
            &[
                ("SLURM_ARRAY_TASK_ID", "14"),
                ("SLURM_ARRAY_TASK_COUNT", "8"),
            ][..],
            "contiguous",
        ),
        (
            &[("AMB_SHARD_COUNT", "2"), ("JOB_COMPLETION_INDEX", "x")][..],
            "not a non-negative",
        ),
    ] {
        let e = Shard::from_env_with(env(vars)).unwrap_err().to_string();
        assert!(e.contains(needle), "{vars:?}: {e}");
    }
}

#[test]
fn a_failing_point_is_an_error_naming_it() {
    let e = run_sweep(&spec(), None, 2, false, |i, v| {
        if i == 3 {
            Err("diverged".into())
        } else {
            lorenz_point(i, v)
        }
    })
    .unwrap_err();
    assert_eq!(
        e,
        SweepError::Point {
            index: 3,
            value: spec().value(3),
            message: "diverged".into()
        }
    );
    // A non-finite sample is refused rather than written as null.
    let e = run_sweep(&spec(), None, 1, false, |i, v| {
        let mut p = lorenz_point(i, v)?;
        p.samples[0] = f64::INFINITY;
        Ok(p)
    })
    .unwrap_err();
    assert!(e.to_string().contains("sample 0 is inf"), "{e}");
}

#[test]
fn more_shards_than_points_leaves_empty_shards_that_still_merge() {
    let small = SweepSpec { steps: 2, ..spec() };
    let files: Vec<(String, SweepFile)> = (0..3)
        .map(|i| {
            let s = Shard::new(i, 3).unwrap();
            let pts = run_sweep(&small, Some(s), 1, false, lorenz_point).unwrap();
            (
                format!("s{i}"),
                SweepFile::new(small.clone(), context(), Some(s), pts),
            )
        })
        .collect();
    assert!(files[2].1.points.is_empty());
    let m = merge(&files).unwrap();
    let w = SweepFile::new(
        small.clone(),
        context(),
        None,
        run_sweep(&small, None, 1, false, lorenz_point).unwrap(),
    );
    assert_eq!(m.to_bytes().unwrap(), w.to_bytes().unwrap());
}

/// Floats written and read back are the same bits (the merge relies on it).
#[test]
fn floats_round_trip_through_the_file() {
    let mut x = 0.123456789f64;
    let samples: Vec<f64> = (0..2000)
        .map(|i| {
            x = (x * 3.99 * (1.0 - x)).abs();
            x * 10f64.powi((i % 40) - 20)
        })
        .collect();
    let s = SweepSpec {
        param: "p".into(),
        from: 0.1,
        to: 0.7,
        steps: 1,
    };
    let p = SweepPoint {
        index: 0,
        value: 0.1,
        samples: samples.clone(),
        lambda_max: Some(-1.0 / 3.0),
        kind: Some(MotionKind::Periodic { period: 3 }),
        extra: json!({"z": 1e-300, "a": [0.1, 0.2]}),
    };
    let f = SweepFile::new(s, json!({}), None, vec![p]);
    let bytes = f.to_bytes().unwrap();
    let back = SweepFile::from_bytes(&bytes, Path::new("t")).unwrap();
    for (a, b) in back.points[0].samples.iter().zip(&samples) {
        assert_eq!(a.to_bits(), b.to_bits());
    }
    assert_eq!(back.to_bytes().unwrap(), bytes);
    assert_eq!(back, f);
}
