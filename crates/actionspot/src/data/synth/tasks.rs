//! The five tasks of the synthetic dataset as data: per task its recording count, nominal
//! durations, grasp height, the events of each action (phase, jitter, detection and flicker
//! probabilities, busy rate), spurious-event rates and sensor noise. The assumptions behind
//! these numbers are the parent module's doc (`data::synth`); the generator there reads them.

/// A real semantic event at a consistent phase of an action.
#[derive(Clone, Copy, Debug)]
pub(super) struct RealEvent {
    /// Mean phase in [0, 1] of the action.
    pub(super) phase: f64,
    /// Gaussian phase jitter (fraction of the action).
    pub(super) phase_sd: f64,
    /// Probability that the detector reports it at all.
    pub(super) p_detect: f64,
    /// Probability of a flicker burst around it when detected.
    pub(super) p_flicker: f64,
}

const fn at_phase(phase: f64, phase_sd: f64, p_detect: f64, p_flicker: f64) -> RealEvent {
    RealEvent {
        phase,
        phase_sd,
        p_detect,
        p_flicker,
    }
}

/// Event behaviour of one action.
#[derive(Clone, Copy, Debug)]
pub(super) struct ActionEvents {
    pub(super) real: &'static [RealEvent],
    /// Per-sample rate of activity-driven events across the whole action.
    pub(super) busy_rate: f64,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum MainMotion {
    Pour,
    OpenBox,
    Unscrew,
    Insert,
}

/// Everything that distinguishes one task.
#[derive(Clone, Copy, Debug)]
pub(super) struct TaskProfile {
    pub(super) name: &'static str,
    pub(super) recordings: usize,
    pub(super) main_action: &'static str,
    pub(super) motion: MainMotion,
    /// Nominal durations (samples at speed 1) of grasp, main, withdraw.
    pub(super) durations: [f64; 3],
    /// Height of the grasp point above the table (m).
    pub(super) grasp_height: f64,
    /// Events of grasp, main, withdraw.
    pub(super) events: [ActionEvents; 3],
    /// Per-sample rate of isolated spurious events over the whole recording.
    pub(super) spurious_rate: f64,
    /// Probability that a spurious event comes with a short burst.
    pub(super) spurious_burst_p: f64,
    /// Sensor noise, sd per axis (m).
    pub(super) sensor_sd: f64,
}

const GRASP: &str = "grasp";
const WITHDRAW: &str = "withdraw";

/// One hand reaching in: appears mid-reach, touches the object near the end (touch detection is
/// unreliable, hence the wide phase spread and flicker).
const GRASP_ONE_HAND: ActionEvents = ActionEvents {
    real: &[
        at_phase(0.40, 0.07, 0.85, 0.2),
        at_phase(0.86, 0.07, 0.85, 0.6),
    ],
    busy_rate: 0.006,
};
/// One hand letting go near the start, disappearing near the end.
const WITHDRAW_ONE_HAND: ActionEvents = ActionEvents {
    real: &[
        at_phase(0.10, 0.05, 0.85, 0.5),
        at_phase(0.85, 0.06, 0.80, 0.2),
    ],
    busy_rate: 0.005,
};

/// The five tasks, in dataset order, with the paper's recording counts.
pub(super) const TASKS: [TaskProfile; 5] = [
    TaskProfile {
        name: "milk_pouring",
        recordings: 20,
        main_action: "pour",
        motion: MainMotion::Pour,
        durations: [95.0, 200.0, 70.0],
        grasp_height: 0.10,
        events: [
            GRASP_ONE_HAND,
            ActionEvents {
                // box leaves table, milk appears in bowl, flow stops, box back on table
                real: &[
                    at_phase(0.08, 0.04, 0.80, 0.3),
                    at_phase(0.42, 0.06, 0.85, 0.5),
                    at_phase(0.72, 0.06, 0.50, 0.3),
                    at_phase(0.95, 0.03, 0.80, 0.3),
                ],
                busy_rate: 0.025,
            },
            WITHDRAW_ONE_HAND,
        ],
        spurious_rate: 0.003,
        spurious_burst_p: 0.25,
        sensor_sd: 0.0015,
    },
    TaskProfile {
        name: "cereal_pouring",
        recordings: 23,
        main_action: "pour",
        motion: MainMotion::Pour,
        durations: [95.0, 210.0, 70.0],
        grasp_height: 0.15,
        events: [
            GRASP_ONE_HAND,
            ActionEvents {
                // box leaves table, cereal appears in bowl, box back on table; cereal is not
                // homogeneous, so segmentation produces a dense stream during the whole pour
                real: &[
                    at_phase(0.08, 0.04, 0.80, 0.3),
                    at_phase(0.38, 0.06, 0.85, 0.6),
                    at_phase(0.95, 0.03, 0.80, 0.3),
                ],
                busy_rate: 0.07,
            },
            WITHDRAW_ONE_HAND,
        ],
        spurious_rate: 0.005,
        spurious_burst_p: 0.25,
        sensor_sd: 0.0015,
    },
    TaskProfile {
        name: "box_opening",
        recordings: 21,
        main_action: "open",
        motion: MainMotion::OpenBox,
        durations: [100.0, 160.0, 75.0],
        grasp_height: 0.06,
        events: [
            ActionEvents {
                // two hands: both appear, both touch the box
                real: &[
                    at_phase(0.35, 0.07, 0.85, 0.2),
                    at_phase(0.50, 0.07, 0.85, 0.2),
                    at_phase(0.82, 0.06, 0.85, 0.5),
                    at_phase(0.92, 0.04, 0.85, 0.5),
                ],
                busy_rate: 0.008,
            },
            ActionEvents {
                // lid separates from the box, lid touches the table
                real: &[
                    at_phase(0.28, 0.06, 0.85, 0.4),
                    at_phase(0.88, 0.05, 0.85, 0.4),
                ],
                busy_rate: 0.02,
            },
            ActionEvents {
                // release lid, release box, both hands disappear
                real: &[
                    at_phase(0.08, 0.04, 0.85, 0.4),
                    at_phase(0.20, 0.05, 0.85, 0.4),
                    at_phase(0.80, 0.06, 0.80, 0.2),
                    at_phase(0.90, 0.05, 0.80, 0.2),
                ],
                busy_rate: 0.006,
            },
        ],
        spurious_rate: 0.004,
        spurious_burst_p: 0.25,
        sensor_sd: 0.002,
    },
    TaskProfile {
        name: "bottle_opening",
        recordings: 20,
        main_action: "unscrew",
        motion: MainMotion::Unscrew,
        durations: [90.0, 210.0, 70.0],
        grasp_height: 0.22,
        events: [
            GRASP_ONE_HAND,
            ActionEvents {
                // constant touching/untouching while twisting; the cap comes off at the end
                real: &[at_phase(0.90, 0.04, 0.80, 0.4)],
                busy_rate: 0.07,
            },
            WITHDRAW_ONE_HAND,
        ],
        spurious_rate: 0.004,
        spurious_burst_p: 0.25,
        sensor_sd: 0.002,
    },
    TaskProfile {
        name: "peg_in_hole",
        recordings: 12,
        main_action: "insert",
        motion: MainMotion::Insert,
        durations: [95.0, 190.0, 75.0],
        grasp_height: 0.05,
        events: [
            ActionEvents {
                real: &[
                    at_phase(0.40, 0.07, 0.85, 0.3),
                    at_phase(0.86, 0.07, 0.85, 0.6),
                ],
                busy_rate: 0.02,
            },
            ActionEvents {
                // peg leaves the table, touches the board, goes into the hole
                real: &[
                    at_phase(0.10, 0.04, 0.80, 0.3),
                    at_phase(0.60, 0.08, 0.80, 0.5),
                    at_phase(0.92, 0.04, 0.85, 0.5),
                ],
                busy_rate: 0.04,
            },
            ActionEvents {
                // release peg; the other (helping) hand passes the cables; hand disappears
                real: &[
                    at_phase(0.10, 0.05, 0.85, 0.5),
                    at_phase(0.60, 0.08, 0.60, 0.4),
                    at_phase(0.90, 0.05, 0.80, 0.3),
                ],
                busy_rate: 0.02,
            },
        ],
        spurious_rate: 0.015,
        spurious_burst_p: 0.35,
        sensor_sd: 0.0025,
    },
];

impl TaskProfile {
    pub(super) fn action_names(&self) -> [&'static str; 3] {
        [GRASP, self.main_action, WITHDRAW]
    }
}
