//! Motion capture to the vehicles, in lockstep with the simulator: from the moment each vehicle
//! connects to the end, the ground station sends it its own pose as ODOMETRY (LOCAL_NED /
//! BODY_FRD, VISION) at `vision.rate_hz` on its own link, and the lab's origin; the mission's
//! tlog holds the same frames.

#[path = "common/lockstep.rs"]
mod lockstep;

use lockstep::{Lockstep, lab_sim, plan_example, start_of};
use skyhook::config::Config;
use skyhook::frames::wrap_pi;
use skyhook::gateway::mocap::sample_from_odometry;
use skyhook::gateway::registry::LinkState;
use skyhook::gateway::vision::OriginState;
use skyhook::link::codec::Decoder;
use skyhook::link::common::{MavEstimatorType, MavFrame, MavMessage, ODOMETRY_DATA};
use skyhook::link::tlog::read_tlog_file;
use skyhook::planning::Metric;

/// An ODOMETRY frame's identity: its time stamp and position bits (the frame carries NaN body
/// rates, so whole messages do not compare equal).
fn key(d: &ODOMETRY_DATA) -> (u64, u32, u32, u32) {
    (d.time_usec, d.x.to_bits(), d.y.to_bits(), d.z.to_bits())
}

/// The NED heading (rad) of a MAVLink quaternion [w, x, y, z] (NED from FRD).
fn ned_heading(q: [f32; 4]) -> f64 {
    let [w, x, y, z] = q.map(f64::from);
    nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(w, x, y, z))
        .euler_angles()
        .2
}

/// Frame count / duration and the largest gap of a list of times (s).
fn rate_and_gap(times: &[f64]) -> (f64, f64) {
    let span = times.last().unwrap() - times.first().unwrap();
    let gap = times.windows(2).map(|w| w[1] - w[0]).fold(0.0, f64::max);
    ((times.len() - 1) as f64 / span, gap)
}

#[test]
fn every_vehicle_gets_its_own_pose_at_the_vision_rate_from_connection_to_the_end() {
    let lab = Config::default();
    let rate = lab.vision.rate_hz;
    let max_sends = lab.vision.origin_max_sends;
    let station_id = u32::from(lab.network.gcs_system_id);
    let plan = plan_example(&lab, "line", Metric::Distance);
    let dir = std::env::temp_dir().join(format!("skyhook-vision-{}", std::process::id()));
    let mut ls = Lockstep::new(lab, lab_sim(), start_of(&plan), &dir.display().to_string())
        .expect("the lockstep loop starts");
    ls.record_uplink();

    // Until every link is up, then 2 s before the mission, 12 s of it, an abort and 4 s more.
    let mut connected_at = [None; 3];
    let mut odometry: [Vec<(f64, ODOMETRY_DATA)>; 3] = Default::default();
    // NED heading of every attitude setpoint and of the latest ODOMETRY sent before it.
    let mut headings: [Vec<(f64, f64)>; 3] = Default::default();
    let mut decoder = Decoder::new();
    let (mut frames, mut errors) = (Vec::new(), Vec::new());
    let mut seen = 0;
    let mut check = |l: &mut Lockstep| {
        for (i, v) in l.station.vehicles().iter().enumerate() {
            if v.link == LinkState::Connected && connected_at[i].is_none() {
                connected_at[i] = Some(l.sim.time_s());
            }
        }
        let uplink = l.uplink.as_ref().unwrap();
        for u in &uplink[seen..] {
            frames.clear();
            decoder.decode_into(&u.bytes, &mut frames, &mut errors);
            for f in &frames {
                if let MavMessage::SET_ATTITUDE_TARGET(sp) = &f.message
                    && let Some((_, told)) = odometry[u.vehicle].last()
                {
                    headings[u.vehicle].push((ned_heading(sp.q), ned_heading(told.q)));
                }
                let MavMessage::ODOMETRY(d) = &f.message else {
                    continue;
                };
                assert_eq!(f.header.system_id, station_id);
                // Its own pose: the simulator's truth for this vehicle, within the motion
                // capture's noise and latency.
                let got = sample_from_odometry(d, u.t_s).unwrap().position_m;
                let truth = l.sim.vehicle(u.vehicle).body.position_m;
                assert!(
                    (got - truth).norm() < 0.01,
                    "vehicle {} told {got}, is at {truth}",
                    u.vehicle + 1
                );
                odometry[u.vehicle].push((u.t_s, d.clone()));
            }
        }
        seen = uplink.len();
        true
    };
    ls.run(5.0, |l| {
        check(l);
        !l.station.all_connected()
    });
    assert!(ls.station.all_connected(), "links did not come up");
    ls.run(2.0, &mut check);
    ls.station
        .start_mission("vision-1".into(), plan.clone())
        .unwrap();
    ls.run(12.0, &mut check);
    ls.station.abort_mission("vision-1").unwrap();
    ls.run(4.0, &mut check);
    let end_s = ls.sim.time_s();

    for i in 0..3 {
        let t0 = connected_at[i].expect("connected");
        let times: Vec<f64> = odometry[i].iter().map(|(t, _)| *t).collect();
        // The first within a period of the connection, the last within a period of the end.
        assert!(
            times[0] >= t0 - 1e-9,
            "vehicle {}: before it connected",
            i + 1
        );
        assert!(
            times[0] - t0 < 1.5 / rate,
            "vehicle {}: first at {}",
            i + 1,
            times[0] - t0
        );
        assert!(end_s - times.last().unwrap() < 1.5 / rate);
        let (hz, gap) = rate_and_gap(&times);
        println!(
            "vehicle {}: {} ODOMETRY, {hz:.2} Hz, largest gap {gap:.4} s",
            i + 1,
            times.len()
        );
        assert!(
            (hz - rate).abs() < 0.03 * rate,
            "vehicle {}: {hz} Hz",
            i + 1
        );
        // 100 Hz motion capture quantizes the 33 ms period to 30 or 40 ms.
        assert!(gap <= 1.0 / rate + 0.011, "vehicle {}: gap {gap} s", i + 1);
        for (_, d) in &odometry[i] {
            assert_eq!(d.frame_id, MavFrame::MAV_FRAME_LOCAL_NED);
            assert_eq!(d.child_frame_id, MavFrame::MAV_FRAME_BODY_FRD);
            assert_eq!(
                d.estimator_type,
                MavEstimatorType::MAV_ESTIMATOR_TYPE_VISION
            );
            assert_eq!(d.reset_counter, 0, "motion capture never went stale");
            assert!(d.pose_covariance[0] > 0.0);
        }
        // The origin went to this vehicle, by its system id, a bounded number of times.
        let status = *ls.station.vision().status(i).unwrap();
        assert_eq!(status.odometry_sent as usize, times.len());
        match status.origin {
            OriginState::Confirmed { sends, .. } => assert!((1..=max_sends).contains(&sends)),
            OriginState::Unconfirmed { sends } => assert_eq!(sends, max_sends),
            other => panic!("vehicle {}: origin {other:?}", i + 1),
        }
    }
    #[allow(deprecated)] // SET_GPS_GLOBAL_ORIGIN, see skyhook::gateway::vision.
    let origins: Vec<(usize, u8)> = ls
        .uplink
        .as_ref()
        .unwrap()
        .iter()
        .flat_map(|u| {
            frames.clear();
            decoder.decode_into(&u.bytes, &mut frames, &mut errors);
            frames
                .iter()
                .filter_map(|f| match &f.message {
                    MavMessage::SET_GPS_GLOBAL_ORIGIN(o) => Some((u.vehicle, o.target_system)),
                    _ => None,
                })
                .collect::<Vec<_>>()
        })
        .collect();
    for i in 0..3 {
        let to_i: Vec<_> = origins.iter().filter(|(v, _)| *v == i).collect();
        assert!(!to_i.is_empty() && to_i.len() <= max_sends as usize);
        assert!(to_i.iter().all(|(_, target)| *target as usize == i + 1));
    }

    // Heading: each vehicle is commanded the heading its ODOMETRY tells it it has (it holds
    // its start heading), in the same NED frame.
    for (i, h) in headings.iter().enumerate() {
        assert!(h.len() > 200, "vehicle {}: {} setpoints", i + 1, h.len());
        let worst = h
            .iter()
            .map(|(cmd, told)| wrap_pi(cmd - told).abs())
            .fold(0.0, f64::max);
        assert!(
            worst < 0.05,
            "vehicle {}: heading commanded {worst} rad off",
            i + 1
        );
    }

    // The tlog: the ODOMETRY frames sent during the mission, every one matched to the vehicle
    // whose link carried it, at the rate from the mission's start to its end.
    let m = ls.station.mission().unwrap();
    let records = read_tlog_file(m.tlog.expect("a tlog"), 0).expect("the tlog parses");
    let start_us = records.first().unwrap().unix_us;
    let end_us = records.last().unwrap().unix_us;
    let mut logged: [Vec<f64>; 3] = Default::default();
    for r in &records {
        let MavMessage::ODOMETRY(d) = &r.message else {
            continue;
        };
        if r.system_id != station_id {
            continue;
        }
        let owner: Vec<usize> = (0..3)
            .filter(|&i| odometry[i].iter().any(|(_, s)| key(s) == key(d)))
            .collect();
        assert_eq!(
            owner.len(),
            1,
            "an ODOMETRY in the tlog that was not sent once: {d:?}"
        );
        logged[owner[0]].push((r.unix_us - start_us) as f64 * 1e-6);
    }
    let span_s = (end_us - start_us) as f64 * 1e-6;
    assert!(span_s > 12.0, "the tlog spans {span_s} s");
    for (i, times) in logged.iter().enumerate() {
        let (hz, gap) = rate_and_gap(times);
        println!(
            "tlog, vehicle {}: {} ODOMETRY, {hz:.2} Hz, gap {gap:.4} s",
            i + 1,
            times.len()
        );
        assert!(times[0] < 1.5 / rate && span_s - times.last().unwrap() < 1.5 / rate);
        assert!(
            (hz - rate).abs() < 0.03 * rate,
            "vehicle {}: {hz} Hz in the tlog",
            i + 1
        );
        assert!(gap <= 1.0 / rate + 0.011);
    }
    std::fs::remove_dir_all(&dir).ok();
}
