//! The paper's published numbers (its Tables 1–5 and the real-robot tiers),
//! transcribed so every report can print them beside its own.
//!
//! Values are mean ± sample std over three groups of 100 episodes, in %,
//! except Table 3 (seconds and tokens). A cell the paper prints without a
//! spread ("0.0") has `std: None`.

use serde::Serialize;

/// One published value.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Published {
    pub mean: f64,
    pub std: Option<f64>,
}

const fn v(mean: f64, std: f64) -> Published {
    Published {
        mean,
        std: Some(std),
    }
}

const fn z() -> Published {
    Published {
        mean: 0.0,
        std: None,
    }
}

/// The paper's skill configurations, in its column order.
pub const CONFIGURATIONS: [&str; 3] = ["RL:Per_Obj", "RL:All_Obj", "IL:All_Obj"];

/// The simulation tasks (scene family = task id), in the paper's order.
pub const TASKS: [&str; 3] = ["prepare-groceries", "set-table", "tidy-house"];

/// The task's short name in the paper's tables.
#[must_use]
pub fn short(task: &str) -> &str {
    match task {
        "prepare-groceries" => "PG",
        "set-table" => "ST",
        "tidy-house" => "TH",
        t => t,
    }
}

/// The milestones k at which Table 2 reports survival for `task`.
#[must_use]
pub fn milestones(task: &str) -> &'static [usize] {
    match task {
        "prepare-groceries" | "set-table" => &[4, 6, 8],
        "tidy-house" => &[4, 8, 12, 16],
        _ => &[],
    }
}

fn config_index(c: &str) -> Option<usize> {
    CONFIGURATIONS.iter().position(|x| *x == c)
}

fn task_index(t: &str) -> Option<usize> {
    TASKS.iter().position(|x| *x == t)
}

/// Table 1: planning validity (Qwen3.6 Flash), methods × (task, configuration).
const TABLE1: [(&str, [[Published; 3]; 3]); 4] = [
    (
        "vlm-direct",
        [
            [v(1.7, 1.2), v(26.3, 1.2), v(32.3, 2.9)],
            [v(6.0, 1.7), v(12.3, 1.2), v(10.3, 1.2)],
            [v(1.0, 1.0), v(22.3, 2.5), v(17.7, 1.5)],
        ],
    ),
    (
        "deco",
        [
            [v(3.0, 3.5), v(31.7, 2.3), v(27.7, 2.3)],
            [v(7.3, 0.6), v(11.3, 0.6), v(12.7, 0.6)],
            [v(3.7, 1.5), v(25.0, 2.0), v(23.0, 1.0)],
        ],
    ),
    (
        "sayplan",
        [
            [v(31.3, 1.2), v(35.3, 2.3), v(33.7, 1.2)],
            [v(19.3, 1.2), v(17.3, 1.2), v(18.0, 1.7)],
            [v(23.7, 1.5), v(16.0, 1.7), v(21.7, 1.2)],
        ],
    ),
    (
        "momastage",
        [
            [v(100.0, 0.0), v(98.3, 1.5), v(99.3, 0.6)],
            [v(96.0, 2.7), v(96.7, 3.1), v(96.7, 2.1)],
            [v(100.0, 0.0), v(96.3, 1.5), v(98.3, 1.5)],
        ],
    ),
];

/// Table 1's validity of `method` on `task` under `config`.
#[must_use]
pub fn validity(method: &str, task: &str, config: &str) -> Option<Published> {
    let (_, rows) = TABLE1.iter().find(|(m, _)| *m == method)?;
    Some(rows[task_index(task)?][config_index(config)?])
}

type SurvivalRow = (&'static str, [&'static [Published]; 3]);

/// Table 2: survival@k per configuration; per method the PG, ST and TH
/// milestones of [`milestones`].
const TABLE2: [[SurvivalRow; 4]; 3] = [
    [
        (
            "gt",
            [
                &[v(20.0, 2.0), v(12.0, 2.0), v(2.3, 1.5)],
                &[v(82.3, 3.1), v(44.7, 1.1), v(25.0, 2.6)],
                &[v(41.3, 3.5), v(15.0, 2.6), v(3.7, 1.1), v(0.7, 1.1)],
            ],
        ),
        (
            "deco",
            [
                &[v(2.0, 3.5), v(1.3, 2.3), z()],
                &[v(4.3, 2.5), v(2.0, 2.6), v(1.0, 1.7)],
                &[v(1.3, 1.1), z(), z(), z()],
            ],
        ),
        (
            "sayplan",
            [
                &[v(5.7, 2.1), v(3.0, 1.7), v(0.7, 0.6)],
                &[v(14.7, 4.0), v(7.7, 3.5), v(3.7, 1.5)],
                &[v(9.0, 4.4), v(1.7, 1.5), z(), z()],
            ],
        ),
        (
            "momastage",
            [
                &[v(27.0, 1.0), v(16.3, 2.9), v(5.3, 2.9)],
                &[v(84.7, 0.6), v(49.7, 3.5), v(30.0, 0.0)],
                &[v(47.0, 2.6), v(21.0, 8.0), v(8.3, 4.0), v(2.7, 2.1)],
            ],
        ),
    ],
    [
        (
            "gt",
            [
                &[v(18.3, 4.2), v(5.7, 0.6), v(3.3, 0.6)],
                &[v(72.7, 2.1), v(32.3, 2.5), v(22.0, 2.0)],
                &[v(34.7, 2.5), v(10.0, 1.0), v(2.3, 0.6), v(0.3, 0.6)],
            ],
        ),
        (
            "deco",
            [
                &[v(3.7, 1.5), z(), z()],
                &[v(10.0, 4.4), v(5.0, 3.6), v(2.3, 2.5)],
                &[v(8.7, 5.5), v(0.7, 0.6), z(), z()],
            ],
        ),
        (
            "sayplan",
            [
                &[v(6.0, 2.6), v(3.0, 2.0), v(0.7, 0.6)],
                &[v(11.3, 4.0), v(7.7, 3.1), v(4.3, 1.1)],
                &[v(8.3, 3.1), v(3.3, 0.6), z(), z()],
            ],
        ),
        (
            "momastage",
            [
                &[v(19.0, 2.0), v(8.0, 2.0), v(3.7, 2.1)],
                &[v(78.3, 7.6), v(35.7, 4.0), v(24.3, 4.6)],
                &[v(32.3, 4.0), v(12.3, 2.3), v(4.0, 0.0), v(1.7, 1.1)],
            ],
        ),
    ],
    [
        (
            "gt",
            [
                &[v(11.7, 3.8), v(4.3, 1.5), v(1.0, 1.0)],
                &[v(70.3, 3.2), v(38.3, 3.5), v(17.3, 2.1)],
                &[v(38.7, 3.5), v(9.0, 0.0), v(3.0, 1.0), v(0.3, 0.6)],
            ],
        ),
        (
            "deco",
            [
                &[v(3.0, 1.0), v(3.0, 1.0), z()],
                &[v(10.0, 1.0), v(4.3, 1.1), v(2.7, 0.6)],
                &[v(8.7, 4.5), v(2.3, 1.5), v(0.3, 0.6), z()],
            ],
        ),
        (
            "sayplan",
            [
                &[v(4.7, 0.6), v(3.7, 1.5), v(0.5, 0.7)],
                &[v(13.3, 2.1), v(6.7, 1.5), v(4.7, 1.1)],
                &[v(11.7, 4.2), v(3.3, 1.1), v(0.7, 1.1), z()],
            ],
        ),
        (
            "momastage",
            [
                &[v(17.0, 3.6), v(7.3, 6.1), v(3.0, 2.6)],
                &[v(72.3, 1.1), v(42.7, 0.6), v(23.0, 1.7)],
                &[v(40.3, 4.2), v(10.7, 2.5), v(5.7, 2.3), v(3.0, 1.0)],
            ],
        ),
    ],
];

/// Table 2's survival@`k` of `method` on `task` under `config`.
#[must_use]
pub fn survival(config: &str, method: &str, task: &str, k: usize) -> Option<Published> {
    let rows = &TABLE2[config_index(config)?];
    let (_, cols) = rows.iter().find(|(m, _)| *m == method)?;
    let at = milestones(task).iter().position(|x| *x == k)?;
    cols[task_index(task)?].get(at).copied()
}

/// One row of Table 3 (PG, RL:Per_Obj): Qwen time, tokens, reasoning
/// tokens; Gemini time, tokens.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct CostRow {
    pub qwen_time_s: Published,
    pub qwen_tokens: Published,
    pub qwen_reasoning: Published,
    pub gemini_time_s: Published,
    pub gemini_tokens: Published,
}

const TABLE3: [(&str, CostRow); 5] = [
    (
        "vlm-direct",
        CostRow {
            qwen_time_s: v(36.7, 0.4),
            qwen_tokens: v(6145.7, 26.3),
            qwen_reasoning: v(5264.7, 42.7),
            gemini_time_s: v(9.7, 0.3),
            gemini_tokens: v(4287.7, 25.4),
        },
    ),
    (
        "deco",
        CostRow {
            qwen_time_s: v(38.2, 0.6),
            qwen_tokens: v(6246.3, 43.6),
            qwen_reasoning: v(5316.0, 40.0),
            gemini_time_s: v(11.8, 0.3),
            gemini_tokens: v(4684.7, 44.5),
        },
    ),
    (
        "sayplan",
        CostRow {
            qwen_time_s: v(28.2, 0.5),
            qwen_tokens: v(5383.7, 30.7),
            qwen_reasoning: v(4278.3, 19.6),
            gemini_time_s: v(11.1, 0.5),
            gemini_tokens: v(4520.3, 34.9),
        },
    ),
    (
        "momastage-full",
        CostRow {
            qwen_time_s: v(30.9, 0.6),
            qwen_tokens: v(7400.7, 29.5),
            qwen_reasoning: v(4595.7, 28.7),
            gemini_time_s: v(10.6, 0.5),
            gemini_tokens: v(6040.3, 41.4),
        },
    ),
    (
        "momastage",
        CostRow {
            qwen_time_s: v(26.3, 0.6),
            qwen_tokens: v(6069.0, 38.2),
            qwen_reasoning: v(3891.0, 38.7),
            gemini_time_s: v(7.8, 0.6),
            gemini_tokens: v(4841.0, 37.8),
        },
    ),
];

/// Table 3's row for `method`.
#[must_use]
pub fn cost(method: &str) -> Option<CostRow> {
    TABLE3.iter().find(|(m, _)| *m == method).map(|(_, r)| *r)
}

/// Table 4 (GPT-5.4 nano, PG): initial / final validity per configuration.
const TABLE4: [(&str, [(Published, Published); 3]); 3] = [
    (
        "sayplan",
        [
            (v(18.7, 1.5), v(18.7, 1.5)),
            (v(20.3, 1.5), v(20.3, 1.5)),
            (v(18.7, 0.6), v(18.7, 0.6)),
        ],
    ),
    (
        "momastage-full",
        [
            (v(19.7, 1.5), v(98.0, 1.0)),
            (v(43.3, 1.5), v(92.7, 0.6)),
            (v(31.7, 2.1), v(93.3, 0.6)),
        ],
    ),
    (
        "momastage",
        [
            (v(38.3, 1.2), v(100.0, 0.0)),
            (v(75.0, 2.0), v(98.7, 0.6)),
            (v(78.7, 1.2), v(98.3, 1.2)),
        ],
    ),
];

/// Table 4's (initial, final) validity of `method` under `config`.
#[must_use]
pub fn validity_initial_final(method: &str, config: &str) -> Option<(Published, Published)> {
    let (_, cols) = TABLE4.iter().find(|(m, _)| *m == method)?;
    Some(cols[config_index(config)?])
}

/// Table 5: (FLE, TLE) shares of failed MoMaStage episodes; PTF is 0.
const TABLE5: [[(Published, Published); 3]; 3] = [
    [
        (v(52.3, 5.0), v(47.7, 5.0)),
        (v(59.3, 4.5), v(40.7, 4.5)),
        (v(52.0, 5.6), v(48.0, 5.6)),
    ],
    [
        (v(70.7, 4.7), v(29.3, 4.7)),
        (v(70.7, 1.5), v(29.3, 1.5)),
        (v(72.7, 3.5), v(27.3, 3.5)),
    ],
    [
        (v(80.0, 5.0), v(20.0, 5.0)),
        (v(81.0, 3.0), v(19.0, 3.0)),
        (v(83.7, 2.5), v(16.3, 2.5)),
    ],
];

/// Table 5's (FLE, TLE) split on `task` under `config`.
#[must_use]
pub fn failure_split(task: &str, config: &str) -> Option<(Published, Published)> {
    Some(TABLE5[task_index(task)?][config_index(config)?])
}

/// The real robot's tiers (text only): MoMaStage's planning validity and
/// task completion, %.
#[must_use]
pub fn kitchen_tier(tier: &str) -> Option<(f64, f64)> {
    match tier {
        "easy" => Some((100.0, 90.0)),
        "medium" => Some((100.0, 80.0)),
        "hard" => Some((100.0, 60.0)),
        _ => None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cells_are_found_by_their_row_and_column() {
        assert_eq!(
            validity("sayplan", "set-table", "IL:All_Obj"),
            Some(v(18.0, 1.7))
        );
        assert_eq!(
            survival("RL:All_Obj", "momastage", "tidy-house", 12),
            Some(v(4.0, 0.0))
        );
        assert_eq!(
            survival("IL:All_Obj", "gt", "prepare-groceries", 8),
            Some(v(1.0, 1.0))
        );
        assert_eq!(survival("RL:Per_Obj", "deco", "tidy-house", 8), Some(z()));
        assert_eq!(survival("RL:Per_Obj", "gt", "tidy-house", 6), None);
        assert_eq!(
            failure_split("prepare-groceries", "RL:All_Obj"),
            Some((v(59.3, 4.5), v(40.7, 4.5)))
        );
        assert_eq!(
            validity_initial_final("momastage-full", "RL:All_Obj").map(|p| p.1),
            Some(v(92.7, 0.6))
        );
        assert_eq!(cost("deco").map(|c| c.qwen_tokens), Some(v(6246.3, 43.6)));
        assert_eq!(validity("gt", "set-table", "RL:Per_Obj"), None);
    }
}
