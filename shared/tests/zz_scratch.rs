use std::path::Path;
#[test]
fn scratch() {
    let base = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../scenarios/thesis-ch5.toml")).unwrap();
    let cases: Vec<(&str, String)> = vec![
        ("unknown top", base.replace("step = 0.01 ", "stepp = 0.01 ")),
        ("unknown in robot", base.replace("m = 6.64", "mass = 6.64")),
        ("unknown in robots", base.replace("theta = 2.8138", "theta = 2.8138\nvx = 1")),
        ("missing R_s", base.replace("R_s = 3.0       # sensing radius [m]\n", "")),
        ("missing gamma_v", base.replace("gamma_v = 2.0\n", "")),
        ("missing duration", base.replace("duration = 20.0   # [s]\n", "")),
        ("missing id", base.replace("id = 3\n", "")),
        ("missing p", base.replace("p = [4.0, 1.0]\n", "")),
        ("missing network", base.replace("[network]\nR_s = 3.0       # sensing radius [m]\nepsilon = 0.2   # σ-norm parameter\n", "")),
        ("wrong type", base.replace("theta = 2.8138", "theta = \"up\"")),
        ("wrong type m", base.replace("m = 6.64", "m = true")),
        ("wrong type p", base.replace("p = [4.0, 1.0]", "p = [4.0]")),
        ("wrong enum", base.replace("kind = \"apf1\"", "kind = \"apf3\"")),
        ("nan", base.replace("m = 6.64", "m = nan")),
        ("neg id", base.replace("id = 3\n", "id = -3\n")),
        ("syntax", base.replace("m = 6.64", "m = = 6.64")),
        ("robots not array", base.replace("[[robots]]\nid = 1\n", "[robots]\nid = 1\n")),
    ];
    for (n, t) in cases {
        let e = flock::Scenario::from_str(&t, Path::new("x.toml")).unwrap_err();
        println!("{n}: {e}");
        let te = toml::from_str::<flock::scenario::ScenarioFile>(&t).unwrap_err();
        println!("   span {:?} -> {:?}", te.span(), te.span().map(|s| &t[s.start..s.end.min(s.start+40)]));
    }
}
