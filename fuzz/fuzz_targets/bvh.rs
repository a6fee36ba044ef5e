//! Fuzz target: the BVH reader on arbitrary bytes must return, never panic; whatever it
//! accepts must write, read back to the same hierarchy and motion, and play.
#![no_main]

use libfuzzer_sys::fuzz_target;
use sinew_geometry::io::bvh::{self, BvhReadOptions};

fuzz_target!(|data: &[u8]| {
    let Ok(motion) = bvh::parse(data, &BvhReadOptions::default()) else {
        return;
    };
    let mut bytes = Vec::new();
    bvh::write(&mut bytes, &motion).expect("an accepted file can be written");
    let back = bvh::parse(&bytes, &BvhReadOptions::default()).expect("the written file reads back");
    assert_eq!(back.joints(), motion.joints());
    assert_eq!(back.end_sites(), motion.end_sites());
    assert_eq!(back.frame_count(), motion.frame_count());
    assert_eq!(back.frames(), motion.frames());
    if motion.frame_count() > 0 {
        let _ = motion.world_positions(0);
        let _ = motion.to_clip("fuzz");
    }
});
