//! `maple plugin new NAME --lang c|rust`: a plugin project that builds and
//! passes `maple envs check` as it stands, with the places to fill in marked
//! `FILL IN`.
//!
//! The project is self-contained, so it builds offline and outside this
//! repository: a C project gets a copy of `maple_env.h` (the ABI this binary
//! speaks) next to its one C file; a Rust project gets a copy of the ABI
//! crate (`maple-env-abi/`) as its path dependency, or, with `--abi-path`, a
//! path dependency on an existing copy. The templates live in
//! `cli/templates/plugin/`.

use anyhow::{Context, bail};
use std::path::{Path, PathBuf};
use std::process::ExitCode;

#[derive(clap::Subcommand)]
pub enum PluginCommand {
    /// Write a plugin project: a C file with its build line, or a Cargo crate on the ABI crate.
    New(NewArgs),
}

/// The language of a new plugin.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Lang {
    C,
    Rust,
}

#[derive(clap::Args)]
pub struct NewArgs {
    /// Plugin name: lowercase letters, digits and `_`, starting with a letter (at most 40);
    /// the library is `libmaple_env_<NAME>.so`, the env id its CamelCase with `-v0`.
    name: String,
    /// The language of the project.
    #[arg(long, value_enum)]
    lang: Lang,
    /// The folder to write (must not exist or be empty). Default: ./NAME.
    #[arg(long)]
    dir: Option<PathBuf>,
    /// Rust only: depend on the ABI crate at this path instead of writing a copy of it.
    #[arg(long)]
    abi_path: Option<PathBuf>,
}

/// Longest plugin name accepted (it becomes a file name and a crate name).
const MAX_NAME: usize = 40;

const HEADER: &str = include_str!("../../env_plugins/abi/include/maple_env.h");
const C_TEMPLATE: &str = include_str!("../templates/plugin/plugin.c");
const CARGO_TEMPLATE: &str = include_str!("../templates/plugin/Cargo.toml");
const LIB_TEMPLATE: &str = include_str!("../templates/plugin/lib.rs");
/// The ABI crate, file by file, as this binary was built with it.
const ABI_CRATE: [(&str, &str); 6] = [
    (
        "Cargo.toml",
        include_str!("../../env_plugins/abi/Cargo.toml"),
    ),
    ("README.md", include_str!("../../env_plugins/abi/README.md")),
    ("include/maple_env.h", HEADER),
    (
        "src/lib.rs",
        include_str!("../../env_plugins/abi/src/lib.rs"),
    ),
    (
        "src/export.rs",
        include_str!("../../env_plugins/abi/src/export.rs"),
    ),
    (
        "src/rng.rs",
        include_str!("../../env_plugins/abi/src/rng.rs"),
    ),
];

pub fn run(c: PluginCommand) -> anyhow::Result<ExitCode> {
    match c {
        PluginCommand::New(a) => new(a),
    }
}

/// Checks a plugin name (see [`NewArgs::name`]).
fn check_name(name: &str) -> anyhow::Result<()> {
    let ok = name.len() <= MAX_NAME
        && name.starts_with(|c: char| c.is_ascii_lowercase())
        && name
            .chars()
            .all(|c| c.is_ascii_lowercase() || c.is_ascii_digit() || c == '_');
    if !ok {
        bail!(
            "plugin name {name:?}: use lowercase letters, digits and `_`, starting with a letter, at most {MAX_NAME} characters (e.g. `cart_pole`)"
        );
    }
    Ok(())
}

/// `cart_pole` → `CartPole-v0`.
fn env_id(name: &str) -> String {
    let camel: String = name
        .split('_')
        .filter(|w| !w.is_empty())
        .map(|w| {
            let mut c = w.chars();
            c.next()
                .map(|f| f.to_ascii_uppercase().to_string() + c.as_str())
                .unwrap_or_default()
        })
        .collect();
    format!("{camel}-v0")
}

fn fill(template: &str, vars: &[(&str, &str)]) -> String {
    vars.iter().fold(template.to_owned(), |t, (k, v)| {
        t.replace(&format!("{{{{{k}}}}}"), v)
    })
}

fn write(path: &Path, text: &str) -> anyhow::Result<()> {
    if let Some(dir) = path.parent() {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    std::fs::write(path, text).with_context(|| format!("writing {}", path.display()))
}

fn new(a: NewArgs) -> anyhow::Result<ExitCode> {
    check_name(&a.name)?;
    if a.lang == Lang::C && a.abi_path.is_some() {
        bail!("--abi-path is for --lang rust (a C project uses the copy of maple_env.h beside it)");
    }
    let dir = a.dir.clone().unwrap_or_else(|| PathBuf::from(&a.name));
    if dir.exists() {
        let empty = dir.is_dir()
            && std::fs::read_dir(&dir)
                .with_context(|| format!("reading {}", dir.display()))?
                .next()
                .is_none();
        if !empty {
            bail!(
                "{} exists and is not an empty folder; choose another --dir",
                dir.display()
            );
        }
    }
    let id = env_id(&a.name);
    let name = a.name.as_str();
    let lib = format!("libmaple_env_{name}{}", std::env::consts::DLL_SUFFIX);
    let (build, check_path) = match a.lang {
        Lang::C => {
            let vars = [("NAME", name), ("ENV_ID", id.as_str())];
            write(&dir.join(format!("{name}.c")), &fill(C_TEMPLATE, &vars))?;
            write(&dir.join("maple_env.h"), HEADER)?;
            let build = format!("cc -O2 -shared -fPIC -I . {name}.c -lm -o {lib}");
            write(
                &dir.join("README.md"),
                &readme(name, &id, &build, &format!("./{lib}"), a.lang),
            )?;
            (build, format!("./{lib}"))
        }
        Lang::Rust => {
            let (abi_path, comment) = match &a.abi_path {
                Some(p) => {
                    let p = std::path::absolute(p).unwrap_or_else(|_| p.clone());
                    if !p.join("Cargo.toml").is_file() {
                        bail!(
                            "--abi-path {}: no Cargo.toml there (point it at the maple-env-abi folder)",
                            p.display()
                        );
                    }
                    (p.display().to_string(), "An existing copy (--abi-path).")
                }
                None => {
                    for (file, text) in ABI_CRATE {
                        write(&dir.join("maple-env-abi").join(file), text)?;
                    }
                    (
                        "maple-env-abi".to_string(),
                        "A copy of the ABI this maple speaks, written beside this file.",
                    )
                }
            };
            if abi_path.contains('"') || abi_path.contains('\\') {
                bail!("--abi-path {abi_path}: the path may not contain `\"` or `\\`");
            }
            let crate_name = name.replace('_', "-");
            let vars = [
                ("NAME", name),
                ("ENV_ID", id.as_str()),
                ("CRATE", crate_name.as_str()),
                ("ABI_PATH", abi_path.as_str()),
                ("ABI_COMMENT", comment),
            ];
            write(&dir.join("Cargo.toml"), &fill(CARGO_TEMPLATE, &vars))?;
            write(&dir.join("src/lib.rs"), &fill(LIB_TEMPLATE, &vars))?;
            write(&dir.join(".gitignore"), "/target\n")?;
            let build = "cargo build --release".to_string();
            let path = format!("target/release/{lib}");
            write(
                &dir.join("README.md"),
                &readme(name, &id, &build, &path, a.lang),
            )?;
            (build, path)
        }
    };
    println!("wrote {} (env {id})", dir.display());
    println!("next:");
    println!("  cd {}", dir.display());
    println!("  {build}");
    println!("  maple envs check {id} --plugin {check_path}");
    println!("then edit the places marked FILL IN");
    Ok(ExitCode::SUCCESS)
}

fn readme(name: &str, id: &str, build: &str, lib: &str, lang: Lang) -> String {
    let source = match lang {
        Lang::C => format!("`{name}.c` (and `maple_env.h`, the ABI 1.1 header, not to be edited)"),
        Lang::Rust => "`src/lib.rs` (on the `maple-env-abi` crate)".to_string(),
    };
    format!(
        "# {name}: a maple env plugin\n\n\
         Written by `maple plugin new`. It builds and passes `maple envs check` as it\n\
         stands; the env in {source} is a placeholder (a point on a line pushed to a\n\
         target). Replace it where the comments say FILL IN.\n\n\
         ```sh\n{build}\nmaple envs check {id} --plugin {lib}\nmaple envs list {id} --plugin {lib}\n\
         maple train --env {id} --plugin {lib} --out runs/{name}\n```\n\n\
         Put the library in a folder listed in `MAPLE_PLUGIN_PATH` (or next to the\n\
         `maple` binary) to drop `--plugin`. The rules a plugin keeps are in the\n\
         comments of `maple_env.h`; maple's plugin README explains them in prose.\n"
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_and_ids() {
        assert_eq!(env_id("cart_pole"), "CartPole-v0");
        assert_eq!(env_id("x2"), "X2-v0");
        for bad in ["", "CartPole", "2d", "a-b", "a b", &"a".repeat(41)] {
            assert!(check_name(bad).is_err(), "{bad:?} accepted");
        }
        assert!(check_name("cart_pole2").is_ok());
    }

    #[test]
    fn templates_have_no_unfilled_placeholder() {
        let vars = [
            ("NAME", "x"),
            ("ENV_ID", "X-v0"),
            ("CRATE", "x"),
            ("ABI_PATH", "p"),
            ("ABI_COMMENT", "c"),
        ];
        for t in [C_TEMPLATE, CARGO_TEMPLATE, LIB_TEMPLATE] {
            let out = fill(t, &vars);
            // A placeholder is `{{UPPER_CASE}}` (C initialisers also open with `{{`).
            let left = out.match_indices("{{").any(|(i, _)| {
                let rest = &out[i + 2..];
                let word: String = rest
                    .chars()
                    .take_while(|c| c.is_ascii_uppercase() || *c == '_')
                    .collect();
                !word.is_empty() && rest[word.len()..].starts_with("}}")
            });
            assert!(!left, "unfilled placeholder in:\n{out}");
            assert!(t.contains("FILL IN") || t == CARGO_TEMPLATE);
        }
    }
}
