//! The host configuration file (TOML).

use momastage_config::HostConfig;

/// Any text: parsing never panics, and a configuration that parses
/// - prints as TOML that parses again and prints the same (so what the
///   host read is what a file written from it says);
/// - has `[sandbox]` limits that check without panicking and, when they
///   pass, lie in the documented ranges;
/// - has adapter tables whose endpoint, allow-list and settings derive
///   without panicking: a parsed endpoint has a host, and with no `allow`
///   the adapter may reach exactly that host; the settings a component is
///   configured with always carry the call timeout.
///
/// # Panics
/// When parsing or a check panics, or a property above fails.
pub fn check_config(data: &[u8]) {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let Ok(config) = HostConfig::parse(text, "fuzz") else {
        return;
    };
    let printed = toml::to_string(&config)
        .unwrap_or_else(|e| panic!("a parsed configuration does not print: {e}"));
    let again = HostConfig::parse(&printed, "printed")
        .unwrap_or_else(|e| panic!("a printed configuration does not parse: {e:#}\n{printed}"));
    let reprinted = toml::to_string(&again)
        .unwrap_or_else(|e| panic!("a reparsed configuration does not print: {e}"));
    assert_eq!(printed, reprinted, "printing is not a fixed point");

    if let Ok(limits) = config.sandbox.limits() {
        if let Some(m) = limits.memory {
            assert!(
                m > 0 && m as u64 <= momastage_config::sandbox::MAX_MEMORY_MIB << 20,
                "memory {m}"
            );
        }
        assert!(limits.fuel != Some(0) && limits.cache_budget != Some(0));
        assert!(limits.describe_deadline.is_none_or(|d| !d.is_zero()));
        assert!(limits.max_skill_budget.is_none_or(|d| {
            !d.is_zero() && d.as_secs() <= momastage_config::sandbox::MAX_SKILL_BUDGET_S
        }));
        assert_eq!(limits.pooling, config.sandbox.pooling != Some(false));
    }

    for (name, adapter) in &config.adapters {
        let (cfg, plugin) = config.adapter(name);
        assert_eq!(&cfg, adapter);
        if let Ok(endpoint) = cfg.endpoint_uri(name, &plugin) {
            let allow = cfg.allow_list(endpoint.as_ref());
            match (&cfg.allow, &endpoint) {
                (Some(a), _) => assert_eq!(&allow, a),
                (None, Some(u)) => {
                    let host = u.host().unwrap_or_else(|| panic!("{u} has no host"));
                    assert_eq!(allow.len(), 1);
                    assert!(allow[0].starts_with(host), "{allow:?} for {u}");
                }
                (None, None) => assert!(allow.is_empty()),
            }
        }
        let timeout = cfg.timeout().as_millis().to_string();
        assert!(
            cfg.settings(&plugin)
                .iter()
                .any(|(k, v)| k == "timeout-ms" && *v == timeout),
            "no timeout-ms setting"
        );
        let _ = cfg.scheme(&plugin).value("fuzz");
    }
}
