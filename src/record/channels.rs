//! The channel table of an itzdem run log: topic names, schema names and encodings. The recorder
//! writes exactly these and the reader accepts exactly these, so this is the one place that
//! defines the log format.

/// Schema and message encoding of every channel (protobuf, FileDescriptorSet schema data).
pub const ENCODING: &str = "protobuf";

/// One channel of the log.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ChannelSpec {
    /// MCAP topic.
    pub topic: &'static str,
    /// Fully-qualified protobuf message name, used as the MCAP schema name.
    pub schema: &'static str,
    /// Whether a readable log must contain this channel.
    pub required: bool,
}

/// `itzdem.Specimen`, written once at the start.
pub const SPECIMEN: ChannelSpec = ChannelSpec {
    topic: "/specimen",
    schema: "itzdem.Specimen",
    required: true,
};
/// `itzdem.ParticleFrame`, periodic.
pub const PARTICLES: ChannelSpec = ChannelSpec {
    topic: "/particles",
    schema: "itzdem.ParticleFrame",
    required: false,
};
/// `itzdem.BondFrame`, periodic.
pub const BONDS: ChannelSpec = ChannelSpec {
    topic: "/bonds",
    schema: "itzdem.BondFrame",
    required: false,
};
/// `itzdem.Crack`, one message per bond break.
pub const CRACKS: ChannelSpec = ChannelSpec {
    topic: "/cracks",
    schema: "itzdem.Crack",
    required: false,
};
/// `itzdem.StressSample`, periodic.
pub const STRESS: ChannelSpec = ChannelSpec {
    topic: "/stress",
    schema: "itzdem.StressSample",
    required: true,
};
/// `itzdem.RunInfo`, once when the run ends (absent from a crashed run).
pub const RUN: ChannelSpec = ChannelSpec {
    topic: "/run",
    schema: "itzdem.RunInfo",
    required: false,
};
/// `foxglove.PointCloud` of the particles, for viewers (optional).
pub const VIZ_PARTICLES: ChannelSpec = ChannelSpec {
    topic: "/viz/particles",
    schema: "foxglove.PointCloud",
    required: false,
};
/// `foxglove.SceneUpdate` at each particle frame with one entity ([`VIZ_CRACKS_ENTITY`])
/// holding every crack so far, for viewers (optional). Logs written before 2026-12-23 have one
/// new entity per batch of new cracks instead (ids `cracks-<batch>`).
pub const VIZ_CRACKS: ChannelSpec = ChannelSpec {
    topic: "/viz/cracks",
    schema: "foxglove.SceneUpdate",
    required: false,
};

/// `itzdem.Segment`, once after `/specimen` in a resumed log segment only (declared by the
/// recorder when written, so a fresh run's log does not have the channel).
pub const SEGMENT: ChannelSpec = ChannelSpec {
    topic: "/segment",
    schema: "itzdem.Segment",
    required: false,
};

/// Every channel, in the order the recorder registers them (`/segment` on demand).
pub const ALL: [ChannelSpec; 9] = [
    SPECIMEN,
    PARTICLES,
    BONDS,
    CRACKS,
    STRESS,
    RUN,
    VIZ_PARTICLES,
    VIZ_CRACKS,
    SEGMENT,
];

/// Frame of reference of the `/viz/*` channels.
pub const VIZ_FRAME_ID: &str = "specimen";

/// Id of the one `/viz/cracks` scene entity, replaced by every message.
pub const VIZ_CRACKS_ENTITY: &str = "cracks";

/// The spec of `topic`, if it is one of ours.
pub fn by_topic(topic: &str) -> Option<&'static ChannelSpec> {
    ALL.iter().find(|c| c.topic == topic)
}

/// Simulation time (s) to MCAP log time (ns). Negative, NaN and sub-nanosecond times map to 0;
/// huge times saturate instead of wrapping.
pub fn time_to_ns(time_s: f64) -> u64 {
    if time_s.is_nan() || time_s <= 0.0 {
        return 0;
    }
    let ns = (time_s * 1e9).round();
    if ns >= u64::MAX as f64 {
        u64::MAX
    } else {
        ns as u64
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn time_conversion_rounds_and_saturates() {
        assert_eq!(time_to_ns(1.5e-9), 2);
        assert_eq!(time_to_ns(0.25), 250_000_000);
        assert_eq!(time_to_ns(-1.0), 0);
        assert_eq!(time_to_ns(f64::NAN), 0);
        assert_eq!(time_to_ns(f64::INFINITY), u64::MAX);
    }

    #[test]
    fn topics_are_unique_and_known() {
        for (i, a) in ALL.iter().enumerate() {
            assert_eq!(by_topic(a.topic), Some(a));
            for b in &ALL[i + 1..] {
                assert_ne!(a.topic, b.topic);
            }
        }
        assert!(by_topic("/nope").is_none());
    }
}
