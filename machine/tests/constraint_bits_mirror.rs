//! The active-constraint bits of the constrained IK travel on the wire in
//! `HapticFeedback::active_constraints`; the machine crate (which must not depend on the IPC
//! crate) and the sample definitions must agree bit for bit.

use henre_machine::constraint_bits as machine;
use henre_shared_types::constraint_bits as wire;

#[test]
fn machine_constraint_bits_equal_the_wire_bits() {
    let pairs = [
        (machine::BOOM_MIN, wire::BOOM_MIN),
        (machine::BOOM_MAX, wire::BOOM_MAX),
        (machine::STICK_MIN, wire::STICK_MIN),
        (machine::STICK_MAX, wire::STICK_MAX),
        (machine::BUCKET_MIN, wire::BUCKET_MIN),
        (machine::BUCKET_MAX, wire::BUCKET_MAX),
        (machine::R_MIN, wire::R_MIN),
        (machine::SWING_MIN, wire::SWING_MIN),
        (machine::SWING_MAX, wire::SWING_MAX),
    ];
    for (m, w) in pairs {
        assert_eq!(m, w);
    }
    // The wire's FIXTURE bit must not collide with any IK bit.
    assert_eq!(pairs.iter().fold(0, |acc, (m, _)| acc | m) & wire::FIXTURE, 0);
}
