//! A CI-sized slice of the attack and soak harness (`secv-attack` runs it at full size):
//! nothing crashes, every command from a session without a token is counted as rejected, token
//! churn leaves no slot behind, and a soak with recording on drops nothing and ends cleanly.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use secv_tests::attack;

#[test]
fn mutated_inputs_crash_no_decoder_or_checker() {
    let r = attack::decoders(40_000, 7);
    eprintln!("{r}");
    assert_eq!(r["crashes"], 0);
    assert_eq!(r["inputs"], 40_000);
}

#[test]
fn the_daemon_counts_every_hostile_command_and_keeps_no_slot() {
    let r = attack::wire_and_churn(2_000, 300, 17563, 11);
    eprintln!("{r}");
    assert_eq!(
        r["rejected_counted"], r["commands"],
        "a command went uncounted"
    );
    assert_eq!(r["info_answers_after"], true);
    assert_eq!(r["controller_drives_after_churn"], true);
    assert_eq!(r["daemon_ended"], "ok");
}

#[test]
fn a_short_soak_with_recording_drops_nothing() {
    let r = attack::soak(0.05, 20.0, 17564);
    eprintln!("{r}");
    let d = &r["diag"];
    for counter in [
        "state_dropped",
        "record_dropped",
        "inbox_dropped",
        "event_dropped",
        "srv_dropped",
    ] {
        assert_eq!(d[counter], 0, "{counter}");
    }
    assert_eq!(d["recorder_failed"], false);
    assert_eq!(r["step_errors"], 0);
    assert_eq!(r["daemon_ended"], "ok");
    assert!(r["simulated_hours"].as_f64().unwrap() >= 0.05);
}
