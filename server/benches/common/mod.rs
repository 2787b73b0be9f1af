//! What the benches share.

/// The CPU's model name with its family and model numbers, from /proc/cpuinfo, e.g. "AMD
/// EPYC (family 25, model 1)": a VM's model name alone does not tell the first EPYC from a
/// Zen 3 (empty where there is none).
pub fn cpu_model() -> String {
    let info = std::fs::read_to_string("/proc/cpuinfo").unwrap_or_default();
    let field = |name: &str| {
        info.lines()
            .find(|l| l.split(':').next().is_some_and(|k| k.trim() == name))
            .map(|l| l.split(':').nth(1).unwrap_or("").trim().to_string())
            .unwrap_or_default()
    };
    let (name, family, model) = (field("model name"), field("cpu family"), field("model"));
    if family.is_empty() {
        name
    } else {
        format!("{name} (family {family}, model {model})")
    }
}
