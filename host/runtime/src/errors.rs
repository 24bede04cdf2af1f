//! Errors as an operator reads them.

/// An error and its causes on one line, `: `-separated. A cause the line
/// already ends with, as `: <cause>`, is left out: many errors print their
/// source in their own message as well as returning it, which `{:#}` would
/// repeat ("opening can0: … No such device: No such device").
#[must_use]
pub fn error_chain(e: &anyhow::Error) -> String {
    let mut line = String::new();
    for cause in e.chain() {
        let text = cause.to_string();
        let said = line
            .strip_suffix(text.as_str())
            .is_some_and(|head| head.ends_with(": "));
        if text.is_empty() || said {
            continue;
        }
        if !line.is_empty() {
            line.push_str(": ");
        }
        line.push_str(&text);
    }
    line
}

#[cfg(test)]
mod error_tests {
    use super::error_chain;

    #[derive(Debug, thiserror::Error)]
    #[error("opening {interface}: {source}")]
    struct Opening {
        interface: String,
        source: std::io::Error,
    }

    #[test]
    fn a_cause_printed_by_its_parent_is_not_repeated() {
        let io = std::io::Error::from_raw_os_error(19);
        let io_text = io.to_string();
        let e = anyhow::Error::new(Opening {
            interface: "can0".into(),
            source: io,
        })
        .context("connecting to the robot");
        assert_eq!(
            error_chain(&e),
            format!("connecting to the robot: opening can0: {io_text}")
        );
        assert_eq!(
            format!("{e:#}").matches(&io_text).count(),
            2,
            "what it avoids"
        );
    }

    #[test]
    fn causes_not_in_the_message_are_kept() {
        let e = anyhow::anyhow!("closed")
            .context("the link closed")
            .context("reading frame 3");
        // "the link closed" ends with "closed", but not as a printed cause.
        assert_eq!(error_chain(&e), "reading frame 3: the link closed: closed");
        let e = anyhow::anyhow!("No such device").context("opening can1");
        assert_eq!(error_chain(&e), "opening can1: No such device");
    }
}
