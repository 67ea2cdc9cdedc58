//! Bindings as they appear in the configuration file.
#![allow(clippy::unwrap_used)] // reason: tests fail loudly on purpose

use lookaround_ports::{Binding, LcmBinding, ShmBinding};

#[test]
fn lcm_and_iceoryx2_bindings_parse_from_toml() {
    let lcm: Binding = toml::from_str("carrier = \"lcm\"\nchannel = \"LOOKAROUND_RGBD\"").unwrap();
    assert_eq!(lcm, Binding::Lcm(LcmBinding::new("LOOKAROUND_RGBD")));
    let shm: Binding =
        toml::from_str("carrier = \"iceoryx2\"\nservice = \"lookaround/rgbd\"\nqueue_depth = 3").unwrap();
    let mut want = ShmBinding::new("lookaround/rgbd");
    want.queue_depth = 3;
    assert_eq!(shm, Binding::Iceoryx2(want));
}

#[test]
fn unknown_keys_and_carriers_are_errors_that_name_them() {
    let err = toml::from_str::<Binding>("carrier = \"lcm\"\nchanel = \"X\"")
        .unwrap_err()
        .to_string();
    assert!(err.contains("chanel"), "{err}");
    let err = toml::from_str::<Binding>("carrier = \"zenoh\"\nchannel = \"X\"")
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("zenoh") && err.contains("lcm") && err.contains("iceoryx2"),
        "{err}"
    );
}
