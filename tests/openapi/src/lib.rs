//! The API's OpenAPI document checked against an independent OpenAPI 3.1
//! model (`oas3`), not the generator that wrote it.

use std::collections::BTreeSet;

/// Check `text`, an OpenAPI document: it parses into the model at version
/// 3.1; it has operations, each with an id used once; every `{param}` of a
/// path is declared by each of its operations as a required path
/// parameter that resolves.
///
/// # Errors
/// The first property that fails, in a sentence.
pub fn check(text: &str) -> Result<usize, String> {
    let spec = oas3::from_json(text).map_err(|e| format!("not an OpenAPI document: {e}"))?;
    let version = spec
        .validate_version()
        .map_err(|e| format!("OpenAPI version: {e}"))?;
    if (version.major, version.minor) != (3, 1) {
        return Err(format!("OpenAPI {version}, not 3.1"));
    }
    let mut ids = BTreeSet::new();
    let mut operations = 0;
    for (path, method, op) in spec.operations() {
        operations += 1;
        let id = op
            .operation_id
            .clone()
            .ok_or_else(|| format!("{method} {path} has no operationId"))?;
        if !ids.insert(id.clone()) {
            return Err(format!("operationId {id} is used twice"));
        }
        let declared = op
            .parameters
            .iter()
            .map(|p| {
                p.resolve(&spec)
                    .map_err(|e| format!("{method} {path}: a parameter: {e:?}"))
            })
            .collect::<Result<Vec<_>, _>>()?;
        for name in path
            .split('/')
            .filter_map(|seg| seg.strip_prefix('{')?.strip_suffix('}'))
        {
            let ok = declared.iter().any(|p| {
                p.name == name
                    && matches!(p.location, oas3::spec::ParameterIn::Path)
                    && p.required == Some(true)
            });
            if !ok {
                return Err(format!(
                    "{method} {path}: the path parameter {name} is not declared"
                ));
            }
        }
    }
    if operations == 0 {
        return Err("no operations".into());
    }
    Ok(operations)
}

#[cfg(test)]
mod tests {
    use super::check;

    #[test]
    fn a_broken_document_is_refused_with_the_reason() {
        assert!(check("{}").is_err());
        let dup = r#"{"openapi":"3.1.0","info":{"title":"t","version":"1"},"paths":{
            "/a":{"get":{"operationId":"x","responses":{}}},
            "/b":{"get":{"operationId":"x","responses":{}}}}}"#;
        assert_eq!(check(dup).unwrap_err(), "operationId x is used twice");
        let undeclared = r#"{"openapi":"3.1.0","info":{"title":"t","version":"1"},"paths":{
            "/runs/{id}":{"get":{"operationId":"get","responses":{}}}}}"#;
        assert_eq!(
            check(undeclared).unwrap_err(),
            "GET /runs/{id}: the path parameter id is not declared"
        );
        let old = r#"{"openapi":"3.0.3","info":{"title":"t","version":"1"},"paths":{}}"#;
        assert!(check(old).is_err());
    }
}
