//! JSON summaries of a run. Each process prints one JSON object; `amb hil`
//! merges the plant's and the controller's into the run summary.
use serde_json::{json, Map, Value};

use amb_link::LinkStats;
use amb_rt::LatencyHistogram;
use amb_signals::AXIS_NAMES;

use crate::ctrl_loop::CtrlLoopReport;
use crate::faults::{FaultKind, FaultSpec};
use crate::plant_loop::PlantLoopReport;
use crate::trace::TraceSummary;

/// `{p50, p99, p999, max, count}` in microseconds.
pub fn percentiles(h: &LatencyHistogram) -> Value {
    let p = h.percentiles_us();
    json!({"p50": p.p50, "p99": p.p99, "p999": p.p999, "max": p.max, "count": p.count})
}

/// A latency histogram as `[[us, count], ...]`: 1 us bins, each labelled
/// by its upper edge (a value of 12.3 us counts in bin 13), non-empty bins
/// only, increasing. Summing the counts of equal bins merges histograms of
/// several runs (`amb jitter`).
pub fn histogram_us(h: &LatencyHistogram) -> Value {
    let mut bins = std::collections::BTreeMap::<u64, u64>::new();
    for (ns, count) in h.buckets() {
        if count > 0 {
            *bins.entry(ns.div_ceil(1000)).or_default() += count;
        }
    }
    json!(bins.into_iter().map(|(us, c)| [us, c]).collect::<Vec<_>>())
}

/// Link counters as JSON.
pub fn link_stats(s: &LinkStats) -> Value {
    json!({
        "sent": s.sent,
        "received": s.received,
        "rejected": s.rejected(),
        "rejected_crc": s.rejected_crc,
        "rejected_repeated": s.rejected_repeated,
        "rejected_sequence": s.rejected_sequence,
        "rejected_length": s.rejected_length,
        "foreign_ignored": s.foreign_ignored,
        "overflow_dropped": s.overflow_dropped,
        "injected_dropped": s.injected_dropped,
        "injected_corrupted": s.injected_corrupted,
        "groups_discarded": s.groups_discarded,
    })
}

/// The peer's status frames as JSON (`null` on links without them).
pub fn peer_status(p: &Option<amb_link::PeerStatus>) -> Value {
    match p {
        None => Value::Null,
        Some(p) => json!({
            "received": p.received,
            "rejected": p.rejected,
            "last_state": p.last.map(|s| s.state),
            "last_flags": p.last.map(|s| s.flags),
            "last_rejected": p.last.map(|s| s.rejected),
        }),
    }
}

/// An observation as JSON, non-finite values as strings (`"NaN"`, `"inf"`).
pub fn observation(o: &amb_plant::Observation) -> Value {
    let v = |xs: &[f64]| -> Value {
        Value::Array(
            xs.iter()
                .map(|x| {
                    if x.is_finite() {
                        json!(x)
                    } else {
                        json!(x.to_string())
                    }
                })
                .collect(),
        )
    };
    json!({
        "sensor_displacement_m": v(&o.sensor_displacement_m),
        "coil_current_a": v(&o.coil_current_a),
        "amb_force_n": v(&o.amb_force_n),
        "tdb_normal_force_n": v(&o.tdb_normal_force_n),
    })
}

/// How long the rotor must stay clear of the TDBs and inside the
/// levitation band at the end of a run to count as levitated again, s.
pub const RELEVITATED_HOLD_S: f64 = 0.2;

/// Per-axis displacement maxima keyed by axis name, um.
pub fn per_axis(v: &[f64; amb_signals::AXES]) -> Value {
    let mut m = Map::new();
    for (k, x) in AXIS_NAMES.iter().zip(v) {
        m.insert(k.to_string(), json!(x));
    }
    Value::Object(m)
}

/// The plant process's summary.
pub fn plant(rep: &PlantLoopReport, trace: &TraceSummary, rt: &str) -> Value {
    json!({
        "role": "plant",
        "pid": std::process::id(),
        "steps": rep.steps,
        "late_commands": rep.late_commands,
        "stale_commands": rep.stale_commands,
        "records_dropped": rep.records_dropped,
        "interrupted": rep.interrupted,
        "landing_ticks": rep.landing_ticks,
        "overruns": rep.overruns,
        "skipped_deadlines": rep.skipped,
        "trace_rows": trace.rows,
        "trace_digest": if rep.records_dropped == 0 { json!(trace.digest) } else { Value::Null },
        "levitated": trace.levitated,
        "max_abs_displacement_um": per_axis(&trace.max_abs_displacement_um),
        "wakeup_latency_us": percentiles(&rep.wakeup),
        "period_jitter_us": percentiles(&rep.period_jitter),
        "compute_us": percentiles(&rep.compute),
        "loop_latency_us": percentiles(&rep.loop_latency),
        "histograms_us": {
            "wakeup": histogram_us(&rep.wakeup),
            "period_jitter": histogram_us(&rep.period_jitter),
            "compute": histogram_us(&rep.compute),
            "loop_latency": histogram_us(&rep.loop_latency),
        },
        "link": link_stats(&rep.link),
        "rt": rt,
        "rejected_range": rep.rejected_range,
        "resent_samples": rep.resent_samples,
        "watchdog": {
            "trips": rep.watchdog.trips,
            "off_ticks": rep.watchdog.off_ticks,
            "longest_off_ticks": rep.watchdog.longest_off_ticks,
            "off_at_end": rep.watchdog.off_at_end,
            "heartbeat_trips": rep.watchdog.heartbeat_trips,
        },
        "faults": rep.faults.iter().map(|f| json!({
            "kind": f.kind.name(),
            "at_tick": f.at_tick,
            "detected_tick": f.detected_tick,
        })).collect::<Vec<_>>(),
        "blow_up": rep.blow_up.map(|b| json!({
            "tick": b.tick,
            "time_s": b.time_s,
            "non_finite": b.non_finite,
            "state_before": observation(&b.before),
            "state_at": observation(&b.at),
        })),
        "non_finite": rep.blow_up.is_some_and(|b| b.non_finite),
        "touchdown": trace.touchdown(),
        "relevitated": trace.relevitated(RELEVITATED_HOLD_S),
        "judged_contact_rows": trace.judged_contact_rows,
        "first_contact_s": trace.first_contact_s,
        "last_contact_s": trace.last_contact_s,
        "amplifiers_off_rows": trace.amplifiers_off_rows,
        "ctrl_heartbeat": peer_status(&rep.peer),
    })
}

/// The controller process's summary.
pub fn ctrl(rep: &CtrlLoopReport, rt: &str) -> Value {
    json!({
        "role": "ctrl",
        "pid": std::process::id(),
        "samples": rep.samples,
        "missed_samples": rep.missed_samples,
        "ended_cleanly": rep.ended_cleanly,
        "compute_us": percentiles(&rep.compute),
        "link": link_stats(&rep.link),
        "rt": rt,
        "resent_commands": rep.resent_commands,
        "rejected_range": rep.rejected_range,
        "amp_off_samples": rep.amp_off_samples,
        "recoveries": rep.recoveries,
        "plant_silent": {
            "events": rep.plant_silent.events,
            "first_after_tick": rep.plant_silent.first_after_tick,
            "first_detected_after_periods": rep.plant_silent.first_detected_after_periods,
            "longest_s": rep.plant_silent.longest_s,
        },
        "board_status": peer_status(&rep.peer),
    })
}

/// The run summary's `faults` list: one entry per injected fault with
/// `kind`, `spec`, `at_s`, `detected` and `detected_after_periods` (null
/// where a rate has no single moment), and for rates the frames
/// `injected` and `rejected`. `ctrls` are the summaries of every
/// controller process of the run (more than one after a restart).
pub fn faults(specs: &[FaultSpec], period_s: f64, plant: &Value, ctrls: &[Value]) -> Value {
    let sum = |vs: &[&Value], path: [&str; 2]| -> u64 {
        vs.iter()
            .map(|v| v[path[0]][path[1]].as_u64().unwrap_or(0))
            .sum()
    };
    let ctrl_refs: Vec<&Value> = ctrls.iter().collect();
    let plant_ref = [plant];
    let mut used = vec![false; plant["faults"].as_array().map_or(0, |a| a.len())];
    let mut out = Vec::new();
    for f in specs {
        let mut e = json!({"kind": f.kind.name(), "spec": f.to_string(), "at_s": f.at_s});
        if f.kind.timed() {
            let rec = plant["faults"].as_array().and_then(|a| {
                a.iter()
                    .enumerate()
                    .find_map(|(i, r)| (!used[i] && r["kind"] == f.kind.name()).then_some((i, r)))
            });
            let (at, det) = match rec {
                Some((i, r)) => {
                    used[i] = true;
                    (r["at_tick"].as_u64(), r["detected_tick"].as_u64())
                }
                None => (None, None),
            };
            if let Some(at) = at {
                e["at_s"] = json!(at as f64 * period_s);
            }
            match f.kind {
                FaultKind::MutePlant => {
                    let p = ctrls
                        .iter()
                        .find(|c| c["plant_silent"]["events"].as_u64().unwrap_or(0) > 0);
                    e["detected"] = json!(p.is_some());
                    e["detected_by"] = json!("controller plant watchdog");
                    e["detected_after_periods"] = p.map_or(Value::Null, |c| {
                        c["plant_silent"]["first_detected_after_periods"].clone()
                    });
                }
                _ => {
                    e["detected"] = json!(det.is_some());
                    e["detected_by"] = json!(match f.kind {
                        FaultKind::KillCtrl => "plant command watchdog",
                        FaultKind::RestartCtrl => "plant: valid commands, amplifiers on",
                        _ => "plant blow-up guard",
                    });
                    e["detected_after_periods"] = match (at, det) {
                        (Some(a), Some(d)) => json!(d.saturating_sub(a)),
                        _ => Value::Null,
                    };
                }
            }
        } else {
            // Sender and receiver of the frames the fault acts on.
            let (tx, rx): (&[&Value], &[&Value]) = match f.kind {
                FaultKind::DropFrames | FaultKind::CorruptFrames | FaultKind::DelayUs => {
                    (&ctrl_refs, &plant_ref)
                }
                _ => (&plant_ref, &ctrl_refs),
            };
            let injected = match f.kind {
                FaultKind::DropFrames | FaultKind::DropSamples => {
                    sum(tx, ["link", "injected_dropped"])
                }
                FaultKind::CorruptFrames | FaultKind::CorruptSamples => {
                    sum(tx, ["link", "injected_corrupted"])
                }
                _ => 0,
            };
            let rejected = sum(rx, ["link", "rejected"]);
            let crc = sum(rx, ["link", "rejected_crc"]);
            // A corrupted frame that the receiver's full buffer dropped
            // before any check was lost, not accepted: only what neither
            // the CRC nor a buffer overflow accounts for could have been.
            let overflow = sum(rx, ["link", "overflow_dropped"]);
            let unaccounted = injected.saturating_sub(crc).saturating_sub(overflow);
            e["value"] = json!(f.value);
            e["injected"] = json!(injected);
            e["rejected"] = json!(rejected);
            e["rejected_crc"] = json!(crc);
            if matches!(f.kind, FaultKind::CorruptFrames | FaultKind::CorruptSamples) {
                e["lost_to_full_buffer_at_most"] =
                    json!(injected.saturating_sub(crc).min(overflow));
                e["unaccounted"] = json!(unaccounted);
            }
            e["detected"] = json!(match f.kind {
                FaultKind::CorruptFrames | FaultKind::CorruptSamples => unaccounted == 0,
                FaultKind::DropFrames | FaultKind::DropSamples =>
                    injected == 0
                        || rejected
                            + plant["late_commands"].as_u64().unwrap_or(0)
                            + plant["resent_samples"].as_u64().unwrap_or(0)
                            > 0,
                _ =>
                    plant["late_commands"].as_u64().unwrap_or(0)
                        + plant["resent_samples"].as_u64().unwrap_or(0)
                        > 0,
            });
            e["detected_by"] = json!(match f.kind {
                FaultKind::CorruptFrames | FaultKind::CorruptSamples =>
                    "receiver integrity check (CRC)",
                FaultKind::DropFrames | FaultKind::DropSamples =>
                    "receiver sequence check, late commands, resent samples",
                _ => "late commands at the plant",
            });
            e["detected_after_periods"] =
                if matches!(f.kind, FaultKind::CorruptFrames | FaultKind::CorruptSamples) {
                    json!(0)
                } else {
                    Value::Null
                };
        }
        out.push(e);
    }
    Value::Array(out)
}

/// Merges the two process summaries into the run summary printed by
/// `amb hil`.
pub fn merge(link: &str, mode: &str, plant: &Value, ctrl: &Value) -> Value {
    let rej = |v: &Value| v["link"]["rejected"].as_u64().unwrap_or(0);
    let foreign = |v: &Value| v["link"]["foreign_ignored"].as_u64().unwrap_or(0);
    let mut out = json!({
        "link": link,
        "mode": mode,
        "steps": plant["steps"],
        "plant_pid": plant["pid"],
        "ctrl_pid": ctrl["pid"],
        "late_commands": plant["late_commands"],
        "rejected_frames": rej(plant) + rej(ctrl),
        "foreign_frames_ignored": foreign(plant) + foreign(ctrl),
        "trace_digest": plant["trace_digest"],
        "levitated": plant["levitated"],
        "max_abs_displacement_um": plant["max_abs_displacement_um"],
        "touchdown": plant["touchdown"],
        "relevitated": plant["relevitated"],
        "non_finite": plant["non_finite"],
        "watchdog_trips": plant["watchdog"]["trips"],
    });
    if mode == "realtime" {
        out["wakeup_latency_us"] = plant["wakeup_latency_us"].clone();
        out["period_jitter_us"] = plant["period_jitter_us"].clone();
        out["compute_us"] = plant["compute_us"].clone();
        out["loop_latency_us"] = plant["loop_latency_us"].clone();
        out["overruns"] = plant["overruns"].clone();
    }
    out["plant"] = plant.clone();
    out["ctrl"] = ctrl.clone();
    out
}

/// Touchdown statistics as JSON, with the penetration bound of a drop:
/// a free fall through the radial clearance `g1` onto a TDB of stiffness
/// `k` with the rigid-body effective mass `m_eff` at that plane hits at
/// `v = sqrt(2 g g1)` and penetrates by at most `v sqrt(m_eff / k) + m_eff g / k`
/// (the spring's energy and static sag; damping only lowers it). The
/// bound reported is twice that for the heavier TDB plane (margin for the
/// rotor's whirl energy at speed and the magnets' decaying pull).
pub fn touchdown(rig: &amb_plant::RigParams, td: &amb_plant::TouchdownStats) -> Value {
    let c = amb_plant::tdb::Contact::new(rig);
    let g = amb_motion::GRAVITY_I_M_S2[0].abs();
    let m = c.effective_mass_kg[0].max(c.effective_mass_kg[1]);
    let k = c.p.stiffness_n_per_m;
    let v = (2.0 * g * c.clearance_m).sqrt();
    let bound_m = 2.0 * (v * (m / k).sqrt() + m * g / k);
    let um = |x: f64| x * 1e6;
    let t = |x: f64| if x < 0.0 { None } else { Some(x) };
    json!({
        "contacts": td.total_contacts(),
        "contacts_per_tdb": {"tdb1": td.contacts[0], "tdb2": td.contacts[1], "axial": td.contacts[2]},
        "max_penetration_um": um(td.max_penetration_m.iter().cloned().fold(0.0, f64::max)),
        "max_penetration_um_per_tdb": {"tdb1": um(td.max_penetration_m[0]), "tdb2": um(td.max_penetration_m[1]), "axial": um(td.max_penetration_m[2])},
        "penetration_bound_um": um(bound_m),
        "max_contact_force_n": td.max_normal_force_n.iter().cloned().fold(0.0, f64::max),
        "max_contact_force_n_per_tdb": {"tdb1": td.max_normal_force_n[0], "tdb2": td.max_normal_force_n[1], "axial": td.max_normal_force_n[2]},
        "first_contact_s": t(td.first_contact_s),
        "last_contact_s": t(td.last_contact_s),
        "contact_time_s": td.contact_time_s,
        "race_speed_rpm": td.race_speed_rad_s.map(|w| w * 30.0 / std::f64::consts::PI),
        "contact_steps": td.fine_steps,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// 196 corrupted samples injected, 194 rejected by the CRC, 2 lost to
    /// the controller's full buffer (20 overflow drops): none can have
    /// been accepted, so the fault counts as detected; with no overflow
    /// the 2 missing ones are unaccounted and it does not.
    #[test]
    fn corrupt_frames_lost_to_a_full_buffer_are_not_reported_as_undetected() {
        let spec: FaultSpec = "corrupt-samples=0.01".parse().unwrap();
        let plant = json!({"link": {"injected_corrupted": 196}, "faults": []});
        let ctrl = |overflow: u64| json!({"link": {"rejected": 194, "rejected_crc": 194, "overflow_dropped": overflow}});
        let v = faults(std::slice::from_ref(&spec), 1e-4, &plant, &[ctrl(20)]);
        assert_eq!(v[0]["detected"], true, "{v}");
        assert_eq!(v[0]["lost_to_full_buffer_at_most"], 2, "{v}");
        assert_eq!(v[0]["unaccounted"], 0, "{v}");
        let v = faults(&[spec], 1e-4, &plant, &[ctrl(0)]);
        assert_eq!(v[0]["detected"], false, "{v}");
        assert_eq!(v[0]["unaccounted"], 2, "{v}");
    }
}
