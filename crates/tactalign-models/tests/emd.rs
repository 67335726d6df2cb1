//! Exact EMD against POT 0.9.7 `ot.emd2` with `metric='euclidean'`, on sets of
//! equal and of unequal sizes (`scripts/make_emd_fixture.py` writes the fixture).

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use tactalign_models::eval::emd::emd;

#[test]
fn agrees_with_pot() {
    let text = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/tests/fixtures/emd_pot.json")).unwrap();
    let fixture: serde_json::Value = serde_json::from_str(&text).unwrap();
    for case in fixture["cases"].as_array().unwrap() {
        let values =
            |k: &str| case[k].as_array().unwrap().iter().map(|v| v.as_f64().unwrap() as f32).collect::<Vec<_>>();
        let dim = case["dim"].as_u64().unwrap() as usize;
        let want = case["emd"].as_f64().unwrap();
        let got = emd(&values("a"), &values("b"), dim).unwrap();
        assert!(((got - want) / want).abs() < 1e-6, "dim {dim}: {got} vs POT {want}");
    }
}
