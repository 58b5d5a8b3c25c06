//! The side channel over the real iceoryx2 services: telemetry arrives in
//! order, a reader that cannot keep up loses samples and counts exactly
//! how many (the publisher never waits), tuning requests are answered, and
//! a client without a server is told so.
use std::time::Duration;

use amb_tap::telemetry::{TapPublisher, TapReader};
use amb_tap::tune::{TuneClient, TuneRequest, TuneResponse, TuneServer, TuneStatus, TuneValue};
use amb_tap::{Event, EventKind, EventSource, PlantTelemetry, TapError};

fn instance(tag: &str) -> String {
    format!("taptest-{tag}-{}", std::process::id())
}

#[test]
fn telemetry_arrives_in_order_and_a_full_reader_loses_counted_samples() {
    let inst = instance("tel");
    let mut reader = TapReader::<PlantTelemetry>::open("test-reader", &inst).unwrap();
    let mut publisher = TapPublisher::<PlantTelemetry>::open("test-pub", &inst).unwrap();
    for k in 0..100u64 {
        publisher.publish(PlantTelemetry {
            tick: 10 * k,
            ..Default::default()
        });
    }
    let mut ticks = Vec::new();
    while let Some(m) = reader.try_recv().unwrap() {
        ticks.push(m.tick);
    }
    assert_eq!(ticks, (0..100).map(|k| 10 * k).collect::<Vec<_>>());
    assert_eq!(reader.lost, 0);
    // 2000 more without reading: the buffer takes SUBSCRIBER_BUFFER, the
    // rest is discarded at the publisher, which never waits.
    for _ in 0..2000 {
        publisher.publish(PlantTelemetry::default());
    }
    let mut got = 0u64;
    while reader.try_recv().unwrap().is_some() {
        got += 1;
    }
    assert_eq!(got, amb_tap::service::SUBSCRIBER_BUFFER as u64);
    publisher.publish(PlantTelemetry::default()); // seq 2100
    assert!(reader.try_recv().unwrap().is_some());
    assert_eq!(
        reader.lost,
        2000 - amb_tap::service::SUBSCRIBER_BUFFER as u64,
        "every discarded sample is counted by its sequence gap"
    );
    assert_eq!(publisher.published(), 2101);
}

#[test]
fn events_of_two_sources_are_counted_per_source() {
    let inst = instance("ev");
    // One service for both here, to check the per-source gap counting.
    let mut reader = TapReader::<Event>::open("test-reader", &inst).unwrap();
    let mut plant = TapPublisher::<Event>::open("test-plant", &inst).unwrap();
    let mut ctrl = TapPublisher::<Event>::open("test-ctrl", &inst).unwrap();
    for k in 0..5 {
        plant.publish(Event::new(
            EventSource::Plant,
            EventKind::Touchdown,
            k,
            0.0,
            "t",
        ));
        ctrl.publish(Event::param_change(
            EventSource::Ctrl,
            k,
            0.0,
            "axis.x1.kp_a_per_m",
            1.0,
            2.0,
        ));
    }
    let mut n = 0;
    while let Some(e) = reader.try_recv().unwrap() {
        if e.source() == EventSource::Ctrl {
            assert_eq!(e.key(), "axis.x1.kp_a_per_m");
            assert_eq!((e.old, e.new), (1.0, 2.0));
        }
        n += 1;
    }
    assert_eq!(n, 10);
    assert_eq!(reader.lost, 0, "interleaved sources are not gaps");
}

#[test]
fn a_tuning_request_is_answered_and_a_missing_server_is_named() {
    let inst = instance("tune");
    let mut client = TuneClient::open(&inst).unwrap();
    let req = TuneRequest::set(&[("axis.x1.kp_a_per_m".into(), 12_000.0)]).unwrap();
    match client.request(&req, Duration::from_millis(200)) {
        Err(TapError::NoServer { instance }) => assert_eq!(instance, inst),
        other => panic!("expected NoServer, got {other:?}"),
    }
    let inst2 = inst.clone();
    let server = std::thread::spawn(move || {
        let mut s = TuneServer::open(&inst2).unwrap();
        let mut answered = 0;
        let until = std::time::Instant::now() + Duration::from_secs(10);
        while answered < 2 && std::time::Instant::now() < until {
            answered += s
                .poll(|r| {
                    let pairs = r.pairs();
                    if pairs[0].1 > 1e7 {
                        return TuneResponse::new(TuneStatus::Refused, "out of range");
                    }
                    let mut a = TuneResponse::new(TuneStatus::Ok, "applied");
                    a.applied_tick = 42;
                    a.set_values(&[TuneValue {
                        key: pairs[0].0.clone(),
                        value: pairs[0].1,
                        unit: "A/m".into(),
                        min: 0.0,
                        max: 1e7,
                    }])
                    .unwrap();
                    a.set_text("rig_name = \"x\"\n").unwrap();
                    a
                })
                .unwrap();
            std::thread::sleep(Duration::from_millis(1));
        }
    });
    let until = std::time::Instant::now() + Duration::from_secs(5);
    while !client.server_present() && std::time::Instant::now() < until {
        std::thread::sleep(Duration::from_millis(5));
    }
    let r = client.request(&req, Duration::from_secs(5)).unwrap();
    assert_eq!(r.status(), TuneStatus::Ok);
    assert_eq!(r.applied_tick, 42);
    assert_eq!(r.values()[0].key, "axis.x1.kp_a_per_m");
    assert_eq!(r.values()[0].unit, "A/m");
    assert_eq!(r.text(), "rig_name = \"x\"\n");
    let bad = TuneRequest::set(&[("axis.x1.kp_a_per_m".into(), 2e7)]).unwrap();
    let r = client.request(&bad, Duration::from_secs(5)).unwrap();
    assert_eq!(r.status(), TuneStatus::Refused);
    assert_eq!(r.message(), "out of range");
    server.join().unwrap();
}

#[test]
fn a_request_refuses_too_many_or_too_long_keys() {
    let many: Vec<(String, f64)> = (0..17).map(|k| (format!("k{k}"), 1.0)).collect();
    assert!(TuneRequest::set(&many).unwrap_err().contains("1 ..= 16"));
    let long = "a".repeat(100);
    assert!(TuneRequest::set(&[(long, 1.0)])
        .unwrap_err()
        .contains("100 bytes"));
}

/// iceoryx2 drops what a publisher sent but no reader took when the
/// publisher goes: this is why the live threads, at the end of a run,
/// wait a moment before dropping their publishers when someone reads
/// (`amb_hil::live`, `amb_hil::tuning`). Should iceoryx2 keep such
/// samples one day, this test fails and the wait can go.
#[test]
fn a_message_not_read_before_its_publisher_goes_is_lost() {
    let inst = instance("gone");
    let alone = TapPublisher::<PlantTelemetry>::open("test-alone", &instance("alone")).unwrap();
    assert_eq!(alone.readers(), 0);
    let mut reader = TapReader::<PlantTelemetry>::open("test-reader", &inst).unwrap();
    {
        let mut publisher = TapPublisher::<PlantTelemetry>::open("test-pub", &inst).unwrap();
        assert_eq!(publisher.readers(), 1);
        publisher.publish(PlantTelemetry {
            tick: 77,
            ..Default::default()
        });
    }
    let got = reader.try_recv().unwrap();
    assert_eq!(
        got.map(|m| m.tick),
        None,
        "the message went with its publisher"
    );
}
