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

/// A relative location whose `minus` names its own DOF (`x − x`, the
/// zero coordinate): a dashpot on it did nothing, and `certify` called
/// the loop certified with exit 0. Refused at the port's, sensor's or
/// actuator's line now.
#[test]
fn a_minus_naming_the_locations_own_dof_is_refused_at_its_line() {
    let dir = tempfile::tempdir().unwrap();
    let model = root().join("models/paper_example2.toml");
    let port =
        "[[port]]\nname = \"p\"\nnode = 1\ndir = \"ux\"\nminus = { node = 1, dir = \"ux\" }\n\
                [[dashpot]]\nbetween = [\"p\", \"ground\"]\nc = 1.0\n";
    let matrix = "[matrix]\nMc = [[1.0]]\nKc = [[1.0]]\n[matrix.displacement]\nHc = [[1.0]]\n\
                  [[matrix.sensor]]\nname = \"y\"\nquantity = \"displacement\"\nnode = 1\ndir = \"ux\"\n\
                  [[matrix.actuator]]\nname = \"u\"\nnode = 2\ndir = \"ux\"\nminus = { node = 2, dir = \"ux\" }\n";
    for (text, at, who) in [(port, 1, "port `p`"), (matrix, 11, "actuator `u`")] {
        let ctrl = write(dir.path(), "ctrl.toml", text);
        let c = ctrl.to_str().unwrap();
        run(["certify", model.to_str().unwrap(), "--controller", c])
            .refused(&[
                &format!("{c}:{at}:"),
                who,
                "`minus` names node",
                "identically zero",
            ])
            .no_panic();
    }
    // a minus on another DOF is a relative port, as before
    let ok = port.replace("minus = { node = 1", "minus = { node = 2");
    let ctrl = write(dir.path(), "ctrl.toml", &ok);
    run([
        "certify",
        model.to_str().unwrap(),
        "--controller",
        ctrl.to_str().unwrap(),
    ])
    .ok();
}

/// `--zero-frequency 1e300` was echoed in its refusal with 301 digits;
/// a MODEL that is a folder got "unknown model format".
#[test]
fn a_huge_threshold_is_echoed_as_written_and_a_folder_model_is_named() {
    let dir = tempfile::tempdir().unwrap();
    let ctrl = root().join("models/controllers/paper_example1.toml");
    let c = ctrl.to_str().unwrap();
    let r = run([
        "certify",
        &plant(),
        "--controller",
        c,
        "--zero-frequency",
        "1e300",
    ])
    .refused(&[
        "--zero-frequency 1e300:",
        "not below the plant's first flexible mode",
    ])
    .no_panic();
    assert!(!r.stderr.contains("000000000000"), "{}", r.stderr);
    let folder = dir.path().join("plant");
    std::fs::create_dir(&folder).unwrap();
    for cmd in ["certify", "info"] {
        let mut argv = vec![cmd, folder.to_str().unwrap()];
        if cmd == "certify" {
            argv.extend(["--controller", c]);
        }
        run(argv)
            .refused(&[folder.to_str().unwrap(), "is a folder; MODEL is a file"])
            .no_panic();
    }
}
