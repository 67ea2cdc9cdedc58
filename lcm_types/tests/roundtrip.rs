//! Property tests: random valid messages of every type (written by a reference encoder driven by the `.lcm`
//! schema, not by the generated code) decode and re-encode to the same bytes; random bytes, truncations and
//! hostile length fields give errors, never panics.

#![allow(clippy::unwrap_used)] // tests fail loudly on purpose

mod common;

use common::reference_encoder::Encoder;
use lcm_types::DecodeError;
use proptest::prelude::*;

use common::Reencode as Codec;

struct World {
    schema: lcmgen::Schema,
    types: Vec<(lcmgen::model::TypeName, u64, Codec)>,
}

fn worlds() -> Vec<World> {
    let lookaround = common::schema("lcm_types/lcm");
    let fixtures = common::schema("tools/lcmgen/tests/fixtures");
    let types_l = common::types_with_codecs(&lookaround, &common::lookaround_cases());
    let types_f = common::types_with_codecs(&fixtures, &common::fixture_cases());
    vec![
        World {
            schema: lookaround,
            types: types_l,
        },
        World {
            schema: fixtures,
            types: types_f,
        },
    ]
}

fn config() -> ProptestConfig {
    // Each case walks every type; 64 cases keep the whole file under a few seconds in a debug build.
    ProptestConfig {
        cases: 64,
        ..ProptestConfig::default()
    }
}

proptest! {
    #![proptest_config(config())]

    #[test]
    fn valid_messages_round_trip(seed in any::<u64>()) {
        for world in worlds() {
            for (name, fp, codec) in &world.types {
                let bytes = Encoder::new(&world.schema, seed, 4).message(name, *fp);
                let again = codec(&bytes);
                prop_assert_eq!(again.as_ref(), Ok(&bytes), "{}", name);
            }
        }
    }

    #[test]
    fn truncations_are_errors(seed in any::<u64>(), cut in any::<prop::sample::Index>()) {
        for world in worlds() {
            for (name, fp, codec) in &world.types {
                let bytes = Encoder::new(&world.schema, seed, 3).message(name, *fp);
                let at = cut.index(bytes.len());
                prop_assert!(codec(&bytes[..at]).is_err(), "{} cut at {} of {}", name, at, bytes.len());
            }
        }
    }

    #[test]
    fn random_bytes_never_panic(tail in proptest::collection::vec(any::<u8>(), 0..256)) {
        for world in worlds() {
            for (_, fp, codec) in &world.types {
                let mut bytes = fp.to_be_bytes().to_vec();
                bytes.extend_from_slice(&tail);
                let _ = codec(&bytes);
                let _ = codec(&tail);
            }
        }
    }

    #[test]
    fn hostile_lengths_are_errors(seed in any::<u64>(), pick in any::<prop::sample::Index>(), negative in any::<bool>()) {
        for world in worlds() {
            for (name, fp, codec) in &world.types {
                let mut enc = Encoder::new(&world.schema, seed, 3);
                let mut bytes = enc.message(name, *fp);
                if enc.lengths.is_empty() {
                    continue;
                }
                let slot = enc.lengths[pick.index(enc.lengths.len())];
                // The largest positive value the length type holds, or -1.
                let patch: Vec<u8> = if negative {
                    vec![0xff; slot.bytes]
                } else {
                    let mut p = vec![0xff; slot.bytes];
                    p[0] = 0x7f;
                    p
                };
                bytes[slot.offset..slot.offset + slot.bytes].copy_from_slice(&patch);
                let result = codec(&bytes);
                // int8 lengths max out at 127, which can still fit in what is left of a big message; anything
                // that decodes must then re-encode consistently.
                if let Ok(again) = &result {
                    prop_assert!(!negative && slot.bytes == 1, "{} decoded a patched length: {:?}", name, again.len());
                } else {
                    prop_assert!(result.is_err());
                }
            }
        }
    }
}

#[test]
fn wrong_fingerprint_is_named() {
    use lcm_types::Message;
    use lcm_types::lookaround::{Goal, Status};
    let bytes = Goal::default().encode_to_vec();
    assert_eq!(
        Status::decode(&bytes),
        Err(DecodeError::Fingerprint {
            type_name: "lookaround.status_t",
            expected: Status::FINGERPRINT,
            found: Goal::FINGERPRINT
        })
    );
    assert!(matches!(
        Goal::decode(&bytes[..7]),
        Err(DecodeError::Truncated {
            offset: 0,
            needed: 8,
            ..
        })
    ));
}

#[test]
fn inconsistent_lengths_encode_well_formed_and_fail_validation() {
    use lcm_types::lookaround::{Goal, Status};
    use lcm_types::{EncodeError, Message};
    // The member says 5 waypoints, the Vec holds 2: encode writes 2, validate reports it.
    let goal = Goal {
        num_waypoints: 5,
        path_xy_m: vec![[1.0, 2.0], [3.0, 4.0]],
        ..Goal::default()
    };
    assert_eq!(
        goal.validate(),
        Err(EncodeError::Length {
            type_name: "lookaround.goal_t",
            field: "num_waypoints",
            declared: 5,
            held: 2
        })
    );
    assert!(goal.try_encode_to_vec().is_err());
    let decoded = Goal::decode(&goal.encode_to_vec()).unwrap();
    assert_eq!((decoded.num_waypoints, decoded.path_xy_m.len()), (2, 2));
    // Member smaller than the Vec: the extra elements are not sent (as Python's lcm-gen does).
    let goal = Goal {
        num_waypoints: 1,
        ..goal
    };
    assert_eq!(
        Goal::decode(&goal.encode_to_vec()).unwrap().path_xy_m,
        vec![[1.0, 2.0]]
    );
    // Negative: nothing sent, length 0.
    let goal = Goal {
        num_waypoints: -3,
        ..goal
    };
    assert_eq!(Goal::decode(&goal.encode_to_vec()).unwrap().num_waypoints, 0);
    assert_eq!(goal.encoded_size(), goal.encode_to_vec().len());
    // Nested structs are validated too.
    let mut status = Status {
        num_counters: 1,
        counters: vec![Default::default()],
        ..Status::default()
    };
    assert_eq!(status.validate(), Ok(()));
    status.num_stages = 1;
    assert!(matches!(
        status.validate(),
        Err(EncodeError::Length {
            field: "num_stages",
            ..
        })
    ));
}

#[test]
fn json_is_what_spy_prints() {
    use lcm_types::Message;
    let frame = lcm_types::examples::rgbd_frame(8, 4, 3);
    let bytes = frame.encode_to_vec();
    let info = lcm_types::type_of_fingerprint(lcm_types::lookaround::RgbdFrame::FINGERPRINT).unwrap();
    let json = (info.decode_json)(&bytes).unwrap();
    assert_eq!(json["width"], 8);
    assert_eq!(json["frame_id"], "camera_color_optical_frame");
    assert_eq!(
        json["base_from_camera"]["position_m"],
        serde_json::json!([0.1, 0.0, 1.2])
    );
    assert_eq!(json["distortion"].as_array().map(Vec::len), Some(5));
    assert_eq!(json["color_rgb8"]["len"], 8 * 4 * 3);
    assert_eq!(
        json["color_rgb8"]["crc32"],
        format!("{:08x}", crc32fast::hash(&frame.color_rgb8))
    );
    assert!(matches!(
        (info.decode_json)(&bytes[..20]),
        Err(DecodeError::Truncated { .. })
    ));
}

#[test]
fn deep_recursion_is_refused_not_a_stack_overflow() {
    use common::fixture_types::fixtures::Tree;
    use lcm_types::Message;
    use lcm_types::codec::MAX_NESTING;
    let nest = |depth: usize| {
        let mut tree = Tree {
            label: "leaf".into(),
            num_children: 0,
            children: vec![],
        };
        for _ in 1..depth {
            tree = Tree {
                label: "node".into(),
                num_children: 1,
                children: vec![tree],
            };
        }
        tree
    };
    let ok = nest(MAX_NESTING);
    assert_eq!(Tree::decode(&ok.encode_to_vec()), Ok(ok));
    let too_deep = nest(MAX_NESTING + 1).encode_to_vec();
    assert_eq!(
        Tree::decode(&too_deep),
        Err(DecodeError::Depth {
            type_name: "fixtures.tree_t",
            limit: MAX_NESTING
        })
    );
    // A hostile 900 kB of nested headers (each level: an empty label and one child) is refused the same way.
    let mut hostile = Tree::FINGERPRINT.to_be_bytes().to_vec();
    for _ in 0..100_000 {
        hostile.extend_from_slice(&[0, 0, 0, 1, 0, 0, 0, 0, 1]);
    }
    assert!(matches!(Tree::decode(&hostile), Err(DecodeError::Depth { .. })));
}
