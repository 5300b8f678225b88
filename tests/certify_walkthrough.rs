//! A first user's walk through `dashpot certify` with bad controller
//! specs: a mistake in the spec is an error at its line, naming what is
//! wrong, with a non-zero exit and nothing written.
mod cli_common;

use cli_common::{root, run, write};

fn plant() -> String {
    root()
        .join("models/paper_example1.toml")
        .to_str()
        .unwrap()
        .to_string()
}

const PORT: &str = "[[port]]\nname = \"m\"\nnode_set = \"m1\"\ndir = \"ux\"\n";

/// Two virtual masses of one name, a mass named like a port, a mass
/// named `ground`: "controller does not fit …: DOF label `mc` is used
/// twice", with no line (and for `ground` a message about a label used
/// twice). Each is refused at the mass's line now, and `--json` is not
/// written.
#[test]
fn a_mass_name_used_twice_is_refused_at_its_line() {
    let dir = tempfile::tempdir().unwrap();
    for (mass, says) in [
        ("mc", "an earlier [[mass]]"),
        ("m", "a [[port]]"),
        ("ground", "virtual ground"),
    ] {
        let text = format!(
            "{PORT}[[mass]]\nname = \"mc\"\nmass = 0.5\n\n[[mass]]\nname = \"{mass}\"\nmass = 0.2\n\
             [[spring]]\nbetween = [\"m\", \"mc\"]\nk = 1.0\n"
        );
        let ctrl = write(dir.path(), "ctrl.toml", &text);
        let json = dir.path().join("cert.json");
        let c = ctrl.to_str().unwrap();
        run([
            "certify",
            &plant(),
            "--controller",
            c,
            "--json",
            json.to_str().unwrap(),
        ])
        .refused(&[&format!("{c}:9:"), &format!("mass `{mass}`"), says])
        .no_panic();
        assert!(!json.exists(), "{} written", json.display());
    }
}

/// Two `[[absorber]]`s on one port (two tuned masses) made two virtual
/// masses of one name and failed with "DOF label `m.absorber` is used
/// twice"; the second gets its own name, and the closed loop has both.
#[test]
fn two_absorbers_on_one_port_both_join_the_loop() {
    let dir = tempfile::tempdir().unwrap();
    let text = format!(
        "{PORT}[[absorber]]\nat = \"m\"\nmass = 0.05\nstiffness = 0.045\ndamping = 0.01\n\
         [[absorber]]\nat = \"m\"\nmass = 0.02\nstiffness = 0.03\ndamping = 0.01\n"
    );
    let ctrl = write(dir.path(), "ctrl.toml", &text);
    let json = dir.path().join("cert.json");
    let r = run([
        "certify",
        &plant(),
        "--controller",
        ctrl.to_str().unwrap(),
        "--json",
        json.to_str().unwrap(),
    ])
    .ok();
    assert!(
        r.stdout.contains("controller 2 DOF"),
        "two absorbers, two controller DOFs: {}",
        r.stdout
    );
    assert!(
        r.stdout.contains("verdict: asymptotically stable"),
        "{}",
        r.stdout
    );
    // Mt = diag(m, mc1, mc2): 3 positive pivots
    assert!(
        r.stdout.contains("Mt: 3 positive, 0 zero, 0 negative"),
        "{}",
        r.stdout
    );
}
