//! Joint orders: the SDK motor order is the robot's; a policy or a model file
//! lists the same 29 joints in an order of its own. A [`JointOrder`] is the
//! validated map between the two (a permutation, by construction), so an
//! index in a file's order cannot be used where an SDK index is meant.

use crate::{ISAAC_TO_SDK, JOINTS, NUM_JOINTS};

/// A joint's index in the SDK motor order (`LowCmd_.motor_cmd[i]`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct SdkJoint(u8);

impl SdkJoint {
    /// The joint at SDK index `i`, if there is one.
    pub fn new(i: usize) -> Option<Self> {
        (i < NUM_JOINTS).then_some(Self(i as u8))
    }
    /// The joint of this name.
    pub fn by_name(name: &str) -> Option<Self> {
        JOINTS
            .iter()
            .position(|j| j.name == name)
            .map(|i| Self(i as u8))
    }
    /// The index into SDK-order arrays.
    pub fn index(self) -> usize {
        self.0 as usize
    }
    /// The joint's name.
    pub fn name(self) -> &'static str {
        JOINTS[self.index()].name
    }
}

/// Why names do not make a joint order.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum JointOrderError {
    #[error("{0} joints listed; the G1 has {NUM_JOINTS}")]
    Count(usize),
    #[error("joint `{0}` is not a G1 joint")]
    Unknown(String),
    #[error("joint `{0}` appears twice")]
    Repeated(String),
}

/// The 29 G1 joints in some order: slot `i` of that order (a policy's action
/// `i`, a file's `i`-th actuated joint) is [`JointOrder::sdk`]`(i)`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct JointOrder {
    to_sdk: [usize; NUM_JOINTS],
    to_slot: [usize; NUM_JOINTS],
}

impl JointOrder {
    /// The SDK order itself.
    pub fn sdk_order() -> Self {
        Self::from_permutation(std::array::from_fn(|i| i))
    }

    /// Isaac Lab's breadth-first order (how Isaac-trained policies list joints).
    pub fn isaac() -> Self {
        Self::from_permutation(ISAAC_TO_SDK)
    }

    /// The order of these names (each G1 joint exactly once).
    pub fn from_names<S: AsRef<str>>(names: &[S]) -> Result<Self, JointOrderError> {
        if names.len() != NUM_JOINTS {
            return Err(JointOrderError::Count(names.len()));
        }
        let mut to_sdk = [0; NUM_JOINTS];
        let mut seen = [false; NUM_JOINTS];
        for (slot, name) in names.iter().enumerate() {
            let name = name.as_ref();
            let joint = SdkJoint::by_name(name)
                .ok_or_else(|| JointOrderError::Unknown(name.to_string()))?;
            if std::mem::replace(&mut seen[joint.index()], true) {
                return Err(JointOrderError::Repeated(name.to_string()));
            }
            to_sdk[slot] = joint.index();
        }
        Ok(Self::from_permutation(to_sdk))
    }

    /// From a permutation known to be one (the constructors above).
    fn from_permutation(to_sdk: [usize; NUM_JOINTS]) -> Self {
        let mut to_slot = [0; NUM_JOINTS];
        for (slot, &sdk) in to_sdk.iter().enumerate() {
            to_slot[sdk] = slot;
        }
        Self { to_sdk, to_slot }
    }

    /// The SDK joint in slot `slot` (panics past the 29 slots, like an array).
    #[inline]
    pub fn sdk(&self, slot: usize) -> SdkJoint {
        SdkJoint(self.to_sdk[slot] as u8)
    }

    /// The SDK index of slot `slot`, for indexing SDK-order arrays in hot loops.
    #[inline]
    pub fn sdk_index(&self, slot: usize) -> usize {
        self.to_sdk[slot]
    }

    /// The slot of an SDK joint in this order.
    #[inline]
    pub fn slot(&self, joint: SdkJoint) -> usize {
        self.to_slot[joint.index()]
    }

    /// Every slot's SDK index, in slot order.
    pub fn sdk_indices(&self) -> &[usize; NUM_JOINTS] {
        &self.to_sdk
    }

    /// The joint names in this order.
    pub fn names(&self) -> [&'static str; NUM_JOINTS] {
        self.to_sdk.map(|k| JOINTS[k].name)
    }

    /// True for the SDK order itself.
    pub fn is_sdk_order(&self) -> bool {
        self.to_sdk.iter().enumerate().all(|(i, &k)| i == k)
    }

    /// `values` (SDK order) rearranged into this order.
    pub fn from_sdk<T: Copy>(&self, values: &[T; NUM_JOINTS]) -> [T; NUM_JOINTS] {
        std::array::from_fn(|slot| values[self.to_sdk[slot]])
    }

    /// `values` (this order) rearranged into the SDK order.
    pub fn to_sdk<T: Copy>(&self, values: &[T; NUM_JOINTS]) -> [T; NUM_JOINTS] {
        std::array::from_fn(|sdk| values[self.to_slot[sdk]])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_round_trip_and_bad_lists_are_typed_errors() {
        let isaac = JointOrder::isaac();
        assert_eq!(JointOrder::from_names(&isaac.names()).unwrap(), isaac);
        assert!(JointOrder::sdk_order().is_sdk_order() && !isaac.is_sdk_order());
        for slot in 0..NUM_JOINTS {
            assert_eq!(isaac.slot(isaac.sdk(slot)), slot);
        }
        let values: [usize; NUM_JOINTS] = std::array::from_fn(|i| 100 + i);
        assert_eq!(isaac.to_sdk(&isaac.from_sdk(&values)), values);
        assert_eq!(isaac.from_sdk(&values)[1], 100 + ISAAC_TO_SDK[1]);
        let mut names = isaac.names().to_vec();
        assert_eq!(
            JointOrder::from_names(&names[..28]),
            Err(JointOrderError::Count(28))
        );
        names[3] = names[0];
        assert!(matches!(
            JointOrder::from_names(&names),
            Err(JointOrderError::Repeated(_))
        ));
        names[3] = "left_tail_joint";
        assert!(matches!(
            JointOrder::from_names(&names),
            Err(JointOrderError::Unknown(_))
        ));
        assert_eq!(
            SdkJoint::by_name("right_wrist_yaw_joint").unwrap().index(),
            28
        );
        assert!(SdkJoint::new(29).is_none());
    }
}
