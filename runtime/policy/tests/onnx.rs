//! The shipped untrained policy (exported by `models/lookaround_models/export_policy.py`) through tract.
#![allow(clippy::unwrap_used)] // reason: tests fail loudly on purpose

use std::path::PathBuf;

use lookaround_policy::{Engine, OnnxPolicy, PolicyError, PolicyInput};

fn untrained() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../models/policies/untrained.onnx")
}

fn maps(k: usize, seed: u32) -> (Vec<f32>, Vec<f32>) {
    let h = (0..k * k)
        .map(|i| ((i as u32).wrapping_mul(2_654_435_761).wrapping_add(seed) % 1000) as f32 / 1000.0);
    let m = (0..k * k).map(|i| if (i / k + i % k) % 7 < 3 { 1.0 } else { 0.0 });
    (h.collect(), m.collect())
}

#[test]
fn the_untrained_policy_loads_and_gives_a_goal_in_the_unit_square() {
    let mut policy = OnnxPolicy::load(&untrained(), 128).unwrap();
    let (h, m) = maps(128, 1);
    let input = PolicyInput {
        disagreement: &h,
        explored: &m,
        yaw_rad: 0.3,
    };
    let goal = policy.goal(&input).unwrap();
    assert!(
        (0.0..=1.0).contains(&goal.u) && (0.0..=1.0).contains(&goal.v),
        "{goal:?}"
    );
    assert_eq!(policy.goal(&input).unwrap(), goal, "deterministic");
    let (h2, _) = maps(128, 99);
    let other = policy
        .goal(&PolicyInput {
            disagreement: &h2,
            explored: &m,
            yaw_rad: 2.0,
        })
        .unwrap();
    assert_ne!(other, goal, "the goal depends on the input");
}

#[test]
fn a_model_of_the_wrong_map_size_is_rejected_naming_file_and_shapes() {
    let err = OnnxPolicy::load(&untrained(), 64).unwrap_err();
    let text = err.to_string();
    assert!(matches!(err, PolicyError::Interface { .. }), "{text}");
    assert!(text.contains("untrained.onnx"), "{text}");
    assert!(text.contains("[1, 2, 64, 64]") && text.contains("128"), "{text}");
}

#[test]
fn a_file_that_is_not_onnx_is_a_load_error() {
    let dir = std::env::temp_dir().join(format!("lookaround-policy-test-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let junk = dir.join("junk.onnx");
    std::fs::write(&junk, b"not a protobuf at all").unwrap();
    assert!(matches!(
        OnnxPolicy::load(&junk, 128),
        Err(PolicyError::Load { .. })
    ));
    let truncated = dir.join("truncated.onnx");
    let bytes = std::fs::read(untrained()).unwrap();
    std::fs::write(&truncated, &bytes[..bytes.len() / 2]).unwrap();
    assert!(OnnxPolicy::load(&truncated, 128).is_err());
    let missing = OnnxPolicy::load(&dir.join("missing.onnx"), 128)
        .unwrap_err()
        .to_string();
    assert!(missing.contains("missing.onnx"), "{missing}");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn bad_inputs_are_errors_not_goals() {
    let mut policy = OnnxPolicy::load(&untrained(), 128).unwrap();
    let (h, m) = maps(128, 1);
    let short = policy.goal(&PolicyInput {
        disagreement: &h[..100],
        explored: &m,
        yaw_rad: 0.0,
    });
    assert!(short.unwrap_err().to_string().contains("16384"));
    let mut nan = h.clone();
    nan[5] = f32::NAN;
    assert!(
        policy
            .goal(&PolicyInput {
                disagreement: &nan,
                explored: &m,
                yaw_rad: 0.0
            })
            .is_err()
    );
    let mut shared = h.clone();
    shared[7] = 1.75; // two uncertain objects in one cell: H above one object's largest score is an input
    policy
        .goal(&PolicyInput {
            disagreement: &shared,
            explored: &m,
            yaw_rad: 0.0,
        })
        .unwrap();
    let mut negative = h.clone();
    negative[7] = -0.5;
    assert!(
        policy
            .goal(&PolicyInput {
                disagreement: &negative,
                explored: &m,
                yaw_rad: 0.0
            })
            .is_err()
    );
    let mut big = m.clone();
    big[0] = 2.0;
    assert!(
        policy
            .goal(&PolicyInput {
                disagreement: &h,
                explored: &big,
                yaw_rad: 0.0
            })
            .is_err()
    );
    assert!(
        policy
            .goal(&PolicyInput {
                disagreement: &h,
                explored: &m,
                yaw_rad: f64::INFINITY
            })
            .is_err()
    );
}

/// Every ONNX file under `models/policies`, its sets in subdirectories included; symlinks are skipped (a
/// set links the networks it shares with the top level, which is read anyway).
fn shipped_policies() -> Vec<PathBuf> {
    let mut dirs = vec![PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../models/policies")];
    let mut files = Vec::new();
    while let Some(dir) = dirs.pop() {
        for entry in std::fs::read_dir(&dir).unwrap() {
            let path = entry.unwrap().path();
            if path.is_symlink() {
                continue;
            }
            if path.is_dir() {
                dirs.push(path);
            } else if path.extension().is_some_and(|e| e == "onnx") {
                files.push(path);
            }
        }
    }
    files.sort();
    files
}

#[test]
fn every_shipped_policy_runs_natively_with_tracts_goals() {
    let files = shipped_policies();
    assert!(files.len() >= 8, "{files:?}");
    for file in files {
        let mut native = OnnxPolicy::load(&file, 128).unwrap();
        assert!(
            native.engine().starts_with("native"),
            "{}: {}",
            file.display(),
            native.engine()
        );
        let mut tract = OnnxPolicy::load_with(&file, 128, Engine::Tract).unwrap();
        assert!(tract.engine().starts_with("tract"), "{}", tract.engine());
        let mut worst = 0.0f32;
        for seed in 0..12u32 {
            let (mut h, m) = maps(128, seed * 31 + 7);
            // Sparse disagreement, as a robot sees it: most cells 0, a few objects' worth above 1.
            if seed % 2 == 1 {
                for (i, v) in h.iter_mut().enumerate() {
                    *v = if i % 211 < 3 { *v * 2.5 } else { 0.0 };
                }
            }
            let input = PolicyInput {
                disagreement: &h,
                explored: &m,
                yaw_rad: f64::from(seed) * 0.55 - 3.0,
            };
            let (a, b) = (native.run(&input).unwrap(), tract.run(&input).unwrap());
            worst = worst
                .max((a.goal.u - b.goal.u).abs())
                .max((a.goal.v - b.goal.v).abs());
            assert_eq!(a.logit_std, b.logit_std, "{}", file.display());
        }
        assert!(
            worst <= 1e-5,
            "{}: native and tract differ by {worst:e}",
            file.display()
        );
    }
}

#[test]
fn a_graph_that_is_not_the_papers_network_runs_on_tract_and_says_why() {
    use prost::Message;
    let bytes = std::fs::read(untrained()).unwrap();
    let mut model = tract_onnx::pb::ModelProto::decode(bytes.as_slice()).unwrap();
    // The second trunk layer scaled by alpha = 0.5: valid ONNX that tract runs, not what policy_net.py
    // exports.
    let graph = model.graph.as_mut().unwrap();
    let gemm = graph
        .node
        .iter_mut()
        .find(|n| n.op_type == "Gemm" && n.input.get(1).is_some_and(|w| w == "trunk.2.weight"))
        .unwrap();
    gemm.attribute.iter_mut().find(|a| a.name == "alpha").unwrap().f = 0.5;
    let dir = std::env::temp_dir().join(format!("lookaround-policy-alpha-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("alpha.onnx");
    std::fs::write(&file, model.encode_to_vec()).unwrap();
    let mut policy = OnnxPolicy::load(&file, 128).unwrap();
    let engine = policy.engine().to_owned();
    assert!(
        engine.starts_with("tract (not the paper's network") && engine.contains("alpha = 0.5"),
        "{engine}"
    );
    let (h, m) = maps(128, 3);
    let input = PolicyInput {
        disagreement: &h,
        explored: &m,
        yaw_rad: 1.0,
    };
    let scaled = policy.run(&input).unwrap();
    let original = OnnxPolicy::load(&untrained(), 128).unwrap().run(&input).unwrap();
    assert!((0.0..=1.0).contains(&scaled.goal.u), "{scaled:?}");
    assert_ne!(scaled.goal, original.goal, "tract ran the changed graph");
    std::fs::remove_dir_all(&dir).unwrap();
}
