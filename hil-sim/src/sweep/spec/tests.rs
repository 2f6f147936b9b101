use super::*;

const SPEC: &str = r#"
        preset = "line"
        controllers = ["vfo-pid-smc", "vfo-ctm"]
        samples = 5
        seed = 3
        [set]
        duration_s = 5.0
        [[vary]]
        key = "perturbation"
        uniform = [0.0, 1.5]
        [[vary]]
        key = "initial.theta_rad"
        normal = { mean = 0.0, std = 0.3, min = -0.5, max = 0.5 }
        [[vary]]
        key = "plant.model"
        grid = ["full", "reduced"]
    "#;

fn plan(text: &str) -> Result<Plan, ScenarioError> {
    Plan::parse(text, Path::new("."))
}

#[test]
fn runs_are_samples_times_grid_times_controllers_and_repeat_from_the_index() {
    let p = plan(SPEC).unwrap();
    assert_eq!((p.samples(), p.runs()), (10, 20));
    let a = p.scenario_of(7).unwrap();
    let b = plan(SPEC).unwrap().scenario_of(7).unwrap();
    assert_eq!(a, b);
    assert_eq!(a.controller, ControllerKind::VfoCtm);
    // runs 6 and 7 are one sample with both controllers: the same plant and noise
    let c = p.scenario_of(6).unwrap();
    assert_eq!((c.perturbation, c.seed), (a.perturbation, a.seed));
    assert!((0.0..=1.5).contains(&a.perturbation) && a.initial.theta_rad.abs() <= 0.5);
    // the grid: samples 0-4 on the full plant, 5-9 on the reduced one
    assert_eq!(p.scenario_of(0).unwrap().plant.model.name(), "full");
    assert_eq!(p.scenario_of(19).unwrap().plant.model.name(), "reduced");
    let draws: Vec<f64> = (0..5)
        .map(|s| p.scenario_of(2 * s).unwrap().perturbation)
        .collect();
    assert!(draws.windows(2).all(|w| w[0] != w[1]), "{draws:?}");
}

#[test]
fn bad_specs_name_what_is_wrong() {
    let cases = [
        (
            SPEC.replace("uniform = [0.0, 1.5]", "uniform = [2.0, 1.5]"),
            "min <= max",
        ),
        (SPEC.replace("samples = 5", "samples = 0"), "must be 1 to"),
        (
            SPEC.replace("\"vfo-pid-smc\", \"vfo-ctm\"", ""),
            "controllers is empty",
        ),
        (
            SPEC.replace("key = \"perturbation\"", "key = \"perturbaton\""),
            "perturbaton",
        ),
        (
            SPEC.replace("uniform = [0.0, 1.5]", "uniform = [0.0, 1.5]\ngrid = [1]"),
            "exactly one",
        ),
        (
            SPEC.replace("grid = [\"full\", \"reduced\"]", "grid = [\"a,b\"]"),
            "commas",
        ),
        (
            SPEC.replace("duration_s = 5.0", "duration_s = -5.0"),
            "duration_s",
        ),
    ];
    for (text, want) in cases {
        let e = plan(&text).unwrap_err().to_string();
        assert!(e.contains(want), "{want}: {e}");
    }
}

/// Every shape of spec that is an error (issue 36, class 5): each replacement of the
/// valid SPEC's text, and what the message must say.
#[test]
fn every_malformed_spec_shape_is_refused() {
    let uniform = "uniform = [0.0, 1.5]";
    let normal = "normal = { mean = 0.0, std = 0.3, min = -0.5, max = 0.5 }";
    let grid = "grid = [\"full\", \"reduced\"]";
    let controllers = "controllers = [\"vfo-pid-smc\", \"vfo-ctm\"]";
    #[rustfmt::skip]
        let cases: &[(&str, &str, &str)] = &[
            // wrong arity
            (uniform, "uniform = [0.0, 1.0, 1.5]", "uniform has 3 values; it takes two"),
            (uniform, "uniform = [0.0]", "uniform has 1 values; it takes two"),
            (uniform, "uniform = []", "uniform has 0 values"),
            (normal, "normal = { mean = 0.0, std = 0.3, min = -0.5 }", "missing field `max`"),
            (normal, "normal = { mean = 0.0, std = 0.3, min = -0.5, max = 0.5, skew = 1 }", "unknown field `skew`"),
            (uniform, "", "give exactly one of uniform, normal, choice, grid"),
            (uniform, "uniform = [0.0, 1.5]\nchoice = [1]", "give exactly one"),
            (grid, "grid = []", "grid is empty"),
            (grid, "choice = []", "choice is empty"),
            // a duplicate
            (grid, "grid = [\"full\", \"full\"]", "grid lists \"full\" twice"),
            (grid, "choice = [\"full\", \"reduced\", \"full\"]", "choice lists \"full\" twice"),
            ("key = \"plant.model\"", "key = \"perturbation\"", "vary `perturbation` appears twice"),
            (controllers, "controllers = [\"vfo-ctm\", \"vfo-ctm\"]", "controllers lists vfo-ctm twice"),
            // a key both set and varied, directly or as a table's key
            ("duration_s = 5.0", "duration_s = 5.0\nperturbation = 0.5", "vary `perturbation`: [set] gives it too (0.5)"),
            ("duration_s = 5.0", "duration_s = 5.0\ninitial = { theta_rad = 0.1 }", "vary `initial.theta_rad`: [set] gives it too"),
            ("duration_s = 5.0", "duration_s = 5.0\nplant = { model = \"full\" }", "vary `plant.model`: [set] gives it too"),
            // a key that no sweep may vary
            ("key = \"plant.model\"", "key = \"controller\"", "vary `controller`: a sweep may not vary it"),
            // mixed types
            (grid, "grid = [\"full\", 1]", "grid mixes a string (\"full\") and a number (1)"),
            (grid, "choice = [true, 0.5]", "choice mixes a boolean (true) and a number (0.5)"),
            // bounds that exclude the distribution's own mean, or themselves
            (normal, "normal = { mean = 0.7, std = 0.3, min = -0.5, max = 0.5 }", "normal's mean 0.7 is outside its bounds [-0.5, 0.5]"),
            (normal, "normal = { mean = 0.0, std = 0.3, min = 0.5, max = -0.5 }", "min <= max"),
            (uniform, "uniform = [1.5, 0.0]", "needs finite min <= max"),
            (uniform, "uniform = [0.0, inf]", "needs finite min <= max"),
        ];
    for (from, to, want) in cases {
        assert!(SPEC.contains(from), "{from}");
        let e = plan(&SPEC.replacen(from, to, 1)).unwrap_err().to_string();
        assert!(e.contains(want), "{to}: `{e}` does not say `{want}`");
    }
    // integers and floats are one kind: a grid may list both
    plan(&SPEC.replace(uniform, "grid = [0, 0.5]")).unwrap();
}

#[test]
fn a_sampled_value_out_of_its_range_fails_that_run_only() {
    let text = SPEC.replace("uniform = [0.0, 1.5]", "uniform = [-3.0, 1.5]");
    let p = plan(&text).unwrap();
    let bad = (0..p.runs()).filter(|&i| p.scenario_of(i).is_err()).count();
    assert!(bad > 0 && bad < p.runs() as usize, "{bad} of {}", p.runs());
}
