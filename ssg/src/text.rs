//! The text notation of preconditions, deltas and plans, used in the full
//! SSG prompt form and read back by [`parse_plan`] and `FromStr`.
//!
//! | form | meaning |
//! | --- | --- |
//! | `true` | the empty precondition |
//! | `at(r)` / `in(a \| b)` | the robot is in `r` / in one of the regions |
//! | `free(g)` / `holding(g, o)` / `holding(g, *)` / `any(g)` | gripper demands |
//! | `set(f)` / `unset(f)` | flag demands (in a precondition) or changes (in a delta) |
//! | `set(receptacle-of(o))` | the receptacle `o` rests in, if any, is open ([`FlagRef`]) |
//! | `set(receptacle-here())` | the receptacle whose reach region the robot is in, if any, is open |
//! | `here(o)` | `o` rests in the robot's current region |
//! | `none` | the empty delta |
//! | `MOVE(a -> b)` / `MOVE(* -> b)` | region move, from `a` or from anywhere |
//! | `ADD(g, o)` / `SUB(g, o)` / `CLEAR(g)` | gripper changes |
//! | `$name` | the node parameter `name` |
//!
//! Clauses are separated by `, `. Plans are one step per line (or separated
//! by `->`, `,` or `;`), each `node` or `node(param=value, …)`; list markers
//! such as `1.` or `-` are ignored, and a JSON array of steps or of node
//! names is read as well.

use std::fmt::{self, Display, Write as _};
use std::str::FromStr;

use crate::error::{Error, Result};
use crate::id::{FlagId, GripperId, SkillId};
use crate::node::{
    Delta, FlagRef, FlagRequirement, GripperChange, GripperCondition, GripperDelta,
    GripperRequirement, Precondition, RegionCondition, RegionMove, Term,
};
use crate::plan::{Argument, Plan, PlanStep};
use crate::state::FlagValue;

/// The longest text the parsers accept (1 MiB for plans, which may be long).
const MAX_TEXT: usize = 1 << 20;

impl Display for Term {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Term::Named(n) => f.write_str(n),
            Term::Param(p) => write!(f, "${p}"),
        }
    }
}

impl Display for FlagRef {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            FlagRef::Named(n) => write!(f, "{n}"),
            FlagRef::ReceptacleOf(t) => write!(f, "receptacle-of({t})"),
            FlagRef::ReceptacleHere => f.write_str("receptacle-here()"),
        }
    }
}

impl FromStr for FlagRef {
    type Err = Error;

    /// A flag name, `receptacle-of(<term>)` or `receptacle-here()`.
    fn from_str(s: &str) -> Result<Self> {
        const WHAT: &str = "flag reference";
        check_len(WHAT, s)?;
        flag_ref(WHAT, Piece { text: s, at: 0 })
    }
}

impl Display for Precondition {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let mut parts: Vec<String> = Vec::new();
        match &self.region {
            RegionCondition::Any => {}
            RegionCondition::Equals(t) => parts.push(format!("at({t})")),
            RegionCondition::OneOf(ts) => parts.push(format!("in({})", join(ts, " | "))),
        }
        for g in &self.grippers {
            parts.push(match &g.condition {
                GripperCondition::Any => format!("any({})", g.gripper),
                GripperCondition::Free => format!("free({})", g.gripper),
                GripperCondition::Holding(t) => format!("holding({}, {t})", g.gripper),
                GripperCondition::HoldingAny => format!("holding({}, *)", g.gripper),
            });
        }
        for fl in &self.flags {
            let word = if fl.value { "set" } else { "unset" };
            parts.push(format!("{word}({})", fl.flag));
        }
        for o in &self.objects_here {
            parts.push(format!("here({o})"));
        }
        if parts.is_empty() {
            f.write_str("true")
        } else {
            f.write_str(&parts.join(", "))
        }
    }
}

impl Display for Delta {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let mut parts: Vec<String> = Vec::new();
        if let Some(m) = &self.region {
            match &m.from {
                Some(from) => parts.push(format!("MOVE({from} -> {})", m.to)),
                None => parts.push(format!("MOVE(* -> {})", m.to)),
            }
        }
        for g in &self.grippers {
            parts.push(match &g.change {
                GripperChange::Add(t) => format!("ADD({}, {t})", g.gripper),
                GripperChange::Sub(t) => format!("SUB({}, {t})", g.gripper),
                GripperChange::Clear => format!("CLEAR({})", g.gripper),
            });
        }
        for fl in &self.flags {
            let word = if fl.value { "SET" } else { "UNSET" };
            parts.push(format!("{word}({})", fl.flag));
        }
        if parts.is_empty() {
            f.write_str("none")
        } else {
            f.write_str(&parts.join(", "))
        }
    }
}

impl Display for PlanStep {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.node.as_str())?;
        if !self.args.is_empty() {
            f.write_char('(')?;
            for (i, a) in self.args.iter().enumerate() {
                if i > 0 {
                    f.write_str(", ")?;
                }
                write!(f, "{}={}", a.name, a.value)?;
            }
            f.write_char(')')?;
        }
        Ok(())
    }
}

impl Display for Plan {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for (i, s) in self.0.iter().enumerate() {
            if i > 0 {
                f.write_char('\n')?;
            }
            write!(f, "{s}")?;
        }
        Ok(())
    }
}

fn join<T: Display>(items: &[T], sep: &str) -> String {
    let mut out = String::new();
    for (i, t) in items.iter().enumerate() {
        if i > 0 {
            out.push_str(sep);
        }
        let _ = write!(out, "{t}");
    }
    out
}

/// A piece of the input with its byte offset, for error positions.
#[derive(Clone, Copy)]
struct Piece<'a> {
    text: &'a str,
    at: usize,
}

impl<'a> Piece<'a> {
    fn trim(self) -> Piece<'a> {
        let start = self.text.len() - self.text.trim_start().len();
        Piece {
            text: self.text.trim(),
            at: self.at + start,
        }
    }
}

fn err(what: &'static str, at: usize, reason: impl Into<String>) -> Error {
    Error::Parse {
        what,
        at,
        reason: reason.into(),
    }
}

/// Splits at `sep` outside parentheses; refuses unbalanced parentheses.
fn split_top<'a>(what: &'static str, p: Piece<'a>, seps: &[&str]) -> Result<Vec<Piece<'a>>> {
    let bytes = p.text.as_bytes();
    let mut out = Vec::new();
    let mut depth = 0usize;
    let mut start = 0usize;
    let mut i = 0usize;
    while i < bytes.len() {
        match bytes[i] {
            b'(' => depth += 1,
            b')' => {
                depth = depth
                    .checked_sub(1)
                    .ok_or_else(|| err(what, p.at + i, "unbalanced ')'"))?;
            }
            _ if depth == 0 => {
                if let Some(sep) = seps.iter().find(|s| bytes[i..].starts_with(s.as_bytes())) {
                    out.push(Piece {
                        text: &p.text[start..i],
                        at: p.at + start,
                    });
                    i += sep.len();
                    start = i;
                    continue;
                }
            }
            _ => {}
        }
        i += 1;
    }
    if depth != 0 {
        return Err(err(what, p.at + p.text.len(), "unbalanced '('"));
    }
    out.push(Piece {
        text: &p.text[start..],
        at: p.at + start,
    });
    Ok(out)
}

/// `keyword(inner)` → (keyword, inner).
fn call<'a>(what: &'static str, p: Piece<'a>) -> Result<(&'a str, Piece<'a>)> {
    let open = p.text.find('(').ok_or_else(|| {
        err(
            what,
            p.at,
            format!("expected `name(…)`, found {:?}", cut(p.text)),
        )
    })?;
    if !p.text.ends_with(')') {
        return Err(err(what, p.at + p.text.len(), "expected ')' at the end"));
    }
    let keyword = p.text[..open].trim();
    let inner = Piece {
        text: &p.text[open + 1..p.text.len() - 1],
        at: p.at + open + 1,
    };
    Ok((keyword, inner))
}

fn cut(s: &str) -> String {
    s.chars().take(40).collect()
}

fn name<'a>(what: &'static str, p: Piece<'a>) -> Result<&'a str> {
    let p = p.trim();
    match crate::id::name_problem(p.text) {
        None => Ok(p.text),
        Some(reason) => Err(err(what, p.at, format!("name {:?} {reason}", cut(p.text)))),
    }
}

fn term(what: &'static str, p: Piece<'_>) -> Result<Term> {
    let p = p.trim();
    if let Some(rest) = p.text.strip_prefix('$') {
        let n = name(
            what,
            Piece {
                text: rest,
                at: p.at + 1,
            },
        )?;
        Ok(Term::Param(n.to_owned()))
    } else {
        Ok(Term::Named(name(what, p)?.to_owned()))
    }
}

fn args2<'a>(what: &'static str, inner: Piece<'a>) -> Result<(Piece<'a>, Piece<'a>)> {
    let parts = split_top(what, inner, &[","])?;
    match parts.as_slice() {
        [a, b] => Ok((*a, *b)),
        _ => Err(err(what, inner.at, "expected two arguments")),
    }
}

fn gripper(what: &'static str, p: Piece<'_>) -> Result<GripperId> {
    GripperId::new(name(what, p)?)
}

fn flag(what: &'static str, p: Piece<'_>) -> Result<FlagId> {
    FlagId::new(name(what, p)?)
}

fn flag_ref(what: &'static str, p: Piece<'_>) -> Result<FlagRef> {
    let p = p.trim();
    if !p.text.contains('(') {
        return Ok(FlagRef::Named(flag(what, p)?));
    }
    let (kw, inner) = call(what, p)?;
    match kw {
        "receptacle-of" => Ok(FlagRef::ReceptacleOf(term(what, inner)?)),
        "receptacle-here" if inner.text.trim().is_empty() => Ok(FlagRef::ReceptacleHere),
        "receptacle-here" => Err(err(what, inner.at, "receptacle-here() takes no argument")),
        other => Err(err(
            what,
            p.at,
            format!(
                "unknown flag reference {:?} (a flag name, receptacle-of(o) or receptacle-here())",
                cut(other)
            ),
        )),
    }
}

fn check_len(what: &'static str, s: &str) -> Result<()> {
    if s.len() > MAX_TEXT {
        return Err(err(what, MAX_TEXT, "input longer than 1 MiB"));
    }
    Ok(())
}

impl FromStr for Precondition {
    type Err = Error;

    /// Reads the notation of the [module docs](self).
    fn from_str(s: &str) -> Result<Self> {
        const WHAT: &str = "precondition";
        check_len(WHAT, s)?;
        let mut pre = Precondition::default();
        let whole = Piece { text: s, at: 0 }.trim();
        if whole.text == "true" || whole.text.is_empty() {
            return Ok(pre);
        }
        let mut region_seen = false;
        for clause in split_top(WHAT, whole, &[","])? {
            let clause = clause.trim();
            let (kw, inner) = call(WHAT, clause)?;
            match kw.to_ascii_lowercase().as_str() {
                "at" | "in" => {
                    if region_seen {
                        return Err(err(WHAT, clause.at, "region given twice"));
                    }
                    region_seen = true;
                    if kw.eq_ignore_ascii_case("at") {
                        pre.region = RegionCondition::Equals(term(WHAT, inner)?);
                    } else if inner.text.trim().is_empty() {
                        pre.region = RegionCondition::OneOf(Vec::new());
                    } else {
                        let ts = split_top(WHAT, inner, &["|"])?
                            .into_iter()
                            .map(|t| term(WHAT, t))
                            .collect::<Result<Vec<_>>>()?;
                        pre.region = RegionCondition::OneOf(ts);
                    }
                }
                "free" | "any" => {
                    let condition = if kw.eq_ignore_ascii_case("free") {
                        GripperCondition::Free
                    } else {
                        GripperCondition::Any
                    };
                    pre.grippers.push(GripperRequirement {
                        gripper: gripper(WHAT, inner)?,
                        condition,
                    });
                }
                "holding" => {
                    let (g, o) = args2(WHAT, inner)?;
                    let condition = if o.trim().text == "*" {
                        GripperCondition::HoldingAny
                    } else {
                        GripperCondition::Holding(term(WHAT, o)?)
                    };
                    pre.grippers.push(GripperRequirement {
                        gripper: gripper(WHAT, g)?,
                        condition,
                    });
                }
                "set" | "unset" => pre.flags.push(FlagRequirement {
                    flag: flag_ref(WHAT, inner)?,
                    value: kw.eq_ignore_ascii_case("set"),
                }),
                "here" => pre.objects_here.push(term(WHAT, inner)?),
                other => {
                    return Err(err(
                        WHAT,
                        clause.at,
                        format!("unknown predicate {:?}", cut(other)),
                    ));
                }
            }
        }
        Ok(pre)
    }
}

impl FromStr for Delta {
    type Err = Error;

    /// Reads the notation of the [module docs](self).
    fn from_str(s: &str) -> Result<Self> {
        const WHAT: &str = "delta";
        check_len(WHAT, s)?;
        let mut delta = Delta::default();
        let whole = Piece { text: s, at: 0 }.trim();
        if whole.text == "none" || whole.text.is_empty() {
            return Ok(delta);
        }
        for clause in split_top(WHAT, whole, &[","])? {
            let clause = clause.trim();
            let (kw, inner) = call(WHAT, clause)?;
            match kw.to_ascii_uppercase().as_str() {
                "MOVE" => {
                    if delta.region.is_some() {
                        return Err(err(WHAT, clause.at, "MOVE given twice"));
                    }
                    let parts = split_top(WHAT, inner, &["->"])?;
                    let [from, to] = parts.as_slice() else {
                        return Err(err(WHAT, inner.at, "expected `MOVE(from -> to)`"));
                    };
                    let from = if from.trim().text == "*" {
                        None
                    } else {
                        Some(term(WHAT, *from)?)
                    };
                    delta.region = Some(RegionMove {
                        from,
                        to: term(WHAT, *to)?,
                    });
                }
                "ADD" | "SUB" => {
                    let (g, o) = args2(WHAT, inner)?;
                    let t = term(WHAT, o)?;
                    let change = if kw.eq_ignore_ascii_case("ADD") {
                        GripperChange::Add(t)
                    } else {
                        GripperChange::Sub(t)
                    };
                    delta.grippers.push(GripperDelta {
                        gripper: gripper(WHAT, g)?,
                        change,
                    });
                }
                "CLEAR" => delta.grippers.push(GripperDelta {
                    gripper: gripper(WHAT, inner)?,
                    change: GripperChange::Clear,
                }),
                "SET" | "UNSET" => delta.flags.push(FlagValue {
                    flag: flag(WHAT, inner)?,
                    value: kw.eq_ignore_ascii_case("SET"),
                }),
                other => {
                    return Err(err(
                        WHAT,
                        clause.at,
                        format!("unknown change {:?}", cut(other)),
                    ));
                }
            }
        }
        Ok(delta)
    }
}

impl FromStr for PlanStep {
    type Err = Error;

    fn from_str(s: &str) -> Result<Self> {
        parse_step(Piece { text: s, at: 0 })
    }
}

/// Arguments of a JSON plan obey the name rules of the text form, so that
/// every plan prints to text that reads back; `at` is where the JSON starts.
fn check_json_arguments(steps: &[PlanStep], at: usize) -> Result<()> {
    for (i, step) in steps.iter().enumerate() {
        for a in &step.args {
            for text in [&a.name, &a.value] {
                if let Some(reason) = crate::id::name_problem(text) {
                    return Err(err(
                        "plan",
                        at,
                        format!("step {}: name {:?} {reason}", i + 1, cut(text)),
                    ));
                }
            }
        }
    }
    Ok(())
}

fn parse_step(p: Piece<'_>) -> Result<PlanStep> {
    const WHAT: &str = "plan step";
    let p = p.trim();
    let (node, args) = if p.text.contains('(') {
        let (kw, inner) = call(WHAT, p)?;
        let node = Piece { text: kw, at: p.at };
        let mut args = Vec::new();
        if !inner.text.trim().is_empty() {
            for a in split_top(WHAT, inner, &[","])? {
                let parts = split_top(WHAT, a, &["="])?;
                let [k, v] = parts.as_slice() else {
                    return Err(err(WHAT, a.at, "expected `param=value`"));
                };
                args.push(Argument::new(name(WHAT, *k)?, name(WHAT, *v)?));
            }
        }
        (node, args)
    } else {
        (p, Vec::new())
    };
    let node = SkillId::new(name(WHAT, node)?)?;
    Ok(PlanStep { node, args })
}

impl FromStr for Plan {
    type Err = Error;

    fn from_str(s: &str) -> Result<Self> {
        parse_plan(s)
    }
}

/// Reads a plan from text: a JSON array (of steps or of node names), or one
/// step per line / separated by `->`, `,` or `;`, with list markers, quotes
/// and backticks ignored.
///
/// # Errors
/// [`Error::Parse`] with the byte offset of the first problem, or
/// [`Error::Json`] for malformed JSON.
pub fn parse_plan(text: &str) -> Result<Plan> {
    const WHAT: &str = "plan";
    check_len(WHAT, text)?;
    let trimmed = text.trim();
    if trimmed.starts_with('[') {
        if let Ok(names) = serde_json::from_str::<Vec<SkillId>>(trimmed) {
            return Ok(names.into_iter().map(PlanStep::new).collect());
        }
        let steps: Vec<PlanStep> = serde_json::from_str(trimmed)?;
        check_json_arguments(&steps, text.len() - text.trim_start().len())?;
        return Ok(Plan(steps));
    }
    let mut steps = Vec::new();
    let mut offset = 0usize;
    for line in text.split_inclusive('\n') {
        let piece = Piece {
            text: line.trim_end_matches(['\n', '\r']),
            at: offset,
        };
        offset += line.len();
        for item in split_top(WHAT, piece, &["->", ",", ";"])? {
            let item = strip_marker(item.trim());
            if item.text.is_empty() {
                continue;
            }
            steps.push(parse_step(item)?);
        }
    }
    Ok(Plan(steps))
}

/// Drops list markers (`1.`, `2)`, `-`, `*`) and surrounding quotes.
fn strip_marker(p: Piece<'_>) -> Piece<'_> {
    let mut t = p.text;
    let mut at = p.at;
    let digits = t.bytes().take_while(u8::is_ascii_digit).count();
    if digits > 0 && matches!(t.as_bytes().get(digits), Some(b'.' | b')' | b':')) {
        at += digits + 1;
        t = &t[digits + 1..];
    } else if let Some(rest) = t.strip_prefix(['-', '*'])
        && rest.starts_with(' ')
    {
        at += 1;
        t = rest;
    }
    let lead = t.len() - t.trim_start().len();
    at += lead;
    t = t.trim();
    let quotes: &[char] = &['`', '"', '\''];
    let lead = t.len() - t.trim_start_matches(quotes).len();
    at += lead;
    t = t.trim_matches(quotes).trim();
    Piece { text: t, at }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn precondition_round_trip() {
        let text = "at(dining-table), free(left), holding(right, $object), holding(left, *), any(right), set(fridge-open), unset(drawer-open), here(cup)";
        let p: Precondition = text.parse().expect("parses");
        assert_eq!(p.to_string(), text);
        let r = "at($to), set(receptacle-here()), set(receptacle-of($object)), unset(receptacle-of(cup))";
        let p: Precondition = r.parse().expect("parses");
        assert_eq!(p.to_string(), r);
        assert_eq!(
            p.flags[1].flag,
            FlagRef::ReceptacleOf(Term::param("object"))
        );
        assert_eq!(
            serde_json::to_string(&p.flags[1]).expect("json"),
            r#"{"flag":"receptacle-of($object)","value":true}"#
        );
        let q: Precondition = "in(a | b | $r)".parse().expect("parses");
        assert_eq!(q.to_string(), "in(a | b | $r)");
        assert_eq!(
            "true".parse::<Precondition>().ok(),
            Some(Precondition::default())
        );
    }

    #[test]
    fn delta_round_trip() {
        let text = "MOVE(* -> pantry), ADD(left, blue-plate), SUB(right, $object), CLEAR(left), SET(fridge-open), UNSET(x)";
        let d: Delta = text.parse().expect("parses");
        assert_eq!(d.to_string(), text);
        let m: Delta = "MOVE(dining-table -> pantry)".parse().expect("parses");
        assert_eq!(m.to_string(), "MOVE(dining-table -> pantry)");
    }

    #[test]
    fn bad_predicates_are_errors() {
        for bad in [
            "at(",
            "at(x",
            "at(X)",
            "free()",
            "holding(left)",
            "frob(x)",
            "at(a), at(b)",
            ")(",
            "here(a b)",
            "set(a,b)",
            "set(receptacle-of())",
            "set(receptacle-here(x))",
            "set(inside-of($o))",
        ] {
            assert!(bad.parse::<Precondition>().is_err(), "{bad}");
        }
        for bad in [
            "MOVE(a)",
            "ADD(left)",
            "MOVE(a -> b), MOVE(b -> c)",
            "CLEAR",
            "X(y)",
        ] {
            assert!(bad.parse::<Delta>().is_err(), "{bad}");
        }
    }

    #[test]
    fn plans_in_many_shapes() {
        let want: Vec<String> = vec!["a".into(), "b-c".into(), "pick(object=cup)".into()];
        for text in [
            "a\nb-c\npick(object=cup)",
            "1. a\n2. b-c\n3. pick(object=cup)\n",
            "- `a`\n- \"b-c\"\n- pick(object=cup)",
            "a -> b-c -> pick(object=cup)",
            "a, b-c, pick(object=cup)",
            r#"[{"node":"a"},{"node":"b-c"},{"node":"pick","args":[{"name":"object","value":"cup"}]}]"#,
        ] {
            let plan = parse_plan(text).expect(text);
            let got: Vec<String> = plan.iter().map(ToString::to_string).collect();
            assert_eq!(got, want, "{text}");
        }
        let names = parse_plan(r#"["a", "b"]"#).expect("json names");
        assert_eq!(names.len(), 2);
    }

    #[test]
    fn json_plan_arguments_follow_the_name_rules() {
        // Found by fuzzing: a JSON plan carried a value its printed text form
        // could not read back.
        let e = parse_plan(r#" [{"node":"navigate","args":[{"name":"to","value":"tab.le"}]}]"#)
            .err()
            .map(|e| e.to_string());
        assert_eq!(
            e.as_deref(),
            Some(
                "cannot parse plan at byte 1: step 1: name \"tab.le\" has characters other than \
                 a-z, 0-9 and '-'"
            )
        );
        let e = parse_plan(r#"[{"node":"a","args":[{"name":"","value":"cup"}]}]"#);
        assert!(e.is_err());
    }

    #[test]
    fn bad_plans_are_errors() {
        for bad in ["Pick-Cup", "a(b)", "a((", "a(x=Y)", "[1,2", "a(x=y"] {
            assert!(parse_plan(bad).is_err(), "{bad}");
        }
        let e = parse_plan("a\nb c").err().map(|e| e.to_string());
        assert_eq!(
            e.as_deref(),
            Some(
                "cannot parse plan step at byte 2: name \"b c\" has characters other than a-z, 0-9 and '-'"
            )
        );
    }
}
