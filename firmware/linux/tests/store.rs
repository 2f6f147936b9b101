//! The stored set through power cuts: a save cut at every write step of the flash (each word,
//! each page erase, mid-operation) and then a boot finds the old set or the new one, never a
//! mix, garbage or a partial set; a missing, corrupt or foreign record boots the defaults and
//! says which.
#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::indexing_slicing,
    clippy::panic
)]

use embassy_futures::block_on;
use firmware::od::Source;
use firmware::params::NodeParams;
use firmware::store::{boot_set, SetStore};
use firmware_linux::flash::{ImageFlash, PAGE};

const PAGES: usize = 2;

fn store(flash: ImageFlash) -> SetStore<ImageFlash> {
    SetStore::new(flash, 0..(PAGES * PAGE) as u32).unwrap()
}

fn set(k: u32) -> NodeParams {
    let mut p = NodeParams::DEFAULT;
    p.vehicle.m = 100.0 + k as f32;
    p.tuning.smc.rho_v = 0.5 + k as f32 / 100.0;
    p
}

fn save(s: &mut SetStore<ImageFlash>, p: &NodeParams) -> Result<(), firmware::od::StoreFault> {
    let mut buf = [0; firmware::params::RECORD_MAX];
    block_on(s.save(p.to_record(&mut buf)))
}

fn boot(image: &[u8]) -> (NodeParams, Source) {
    block_on(boot_set(
        &mut store(ImageFlash::of_image(image)),
        &NodeParams::DEFAULT,
    ))
}

#[test]
fn an_empty_store_boots_the_defaults_and_a_saved_set_survives_a_restart() {
    let mut s = store(ImageFlash::erased(PAGES));
    let (p, source) = block_on(boot_set(&mut s, &NodeParams::DEFAULT));
    assert_eq!((p, source), (NodeParams::DEFAULT, Source::Defaults));
    save(&mut s, &set(1)).unwrap();
    let image = s.into_flash().image().to_vec();
    assert_eq!(boot(&image), (set(1), Source::Stored));
    // a restore stores the tombstone: the defaults again
    let mut s = store(ImageFlash::of_image(&image));
    block_on(s.erase()).unwrap();
    assert_eq!(
        boot(s.into_flash().image()),
        (NodeParams::DEFAULT, Source::Defaults)
    );
}

/// The write steps a save of set `k` takes on a store holding `flash`, and the pages it erases.
fn steps_of_save(flash: &ImageFlash, k: u32) -> (usize, usize) {
    let mut s = store(flash.clone());
    save(&mut s, &set(k)).unwrap();
    let after = s.into_flash();
    (
        after.steps() - flash.steps(),
        after.erases() - flash.erases(),
    )
}

/// Saves 0..=n, then save n + 1 cut after each possible number of write steps; each boot
/// finds set n or set n + 1. With n up to 12 the saves fill both pages several times over,
/// so the cuts also fall inside page erases and the map's moving of items to a fresh page.
#[test]
fn a_save_cut_at_any_write_step_boots_the_old_set_or_the_new_one() {
    let mut checked = 0;
    let mut erasing = 0;
    for n in 0..12u32 {
        let mut s = store(ImageFlash::erased(PAGES));
        for k in 0..=n {
            save(&mut s, &set(k)).unwrap();
        }
        let before = s.into_flash();
        let (steps, erases) = steps_of_save(&before, n + 1);
        erasing += usize::from(erases > 0);
        for cut in 0..=steps {
            let mut flash = before.clone();
            flash.cut_after(cut);
            let mut s = store(flash);
            let saved = save(&mut s, &set(n + 1)).is_ok();
            let (p, source) = boot(s.into_flash().image());
            assert_eq!(source, Source::Stored, "n {n}, cut after {cut} steps");
            assert!(
                p == set(n) || p == set(n + 1),
                "n {n}, cut after {cut} of {steps} steps: booted m = {}",
                p.vehicle.m
            );
            if saved {
                assert_eq!(p, set(n + 1), "a save that returned Ok is kept");
            }
            checked += 1;
        }
    }
    assert!(checked > 100, "{checked} cuts");
    // some saves erased a page to make room: cuts fell inside erases too
    assert!(erasing >= 2, "{erasing} of the saves erased a page");
}

#[test]
fn a_corrupt_or_foreign_record_boots_the_defaults_and_says_which() {
    // a flipped bit anywhere: the map's own item CRC hides the item, or the record's check
    // refuses it; either way the stored set or the defaults, never a partial set
    let mut s = store(ImageFlash::erased(PAGES));
    save(&mut s, &set(3)).unwrap();
    let image = s.into_flash().image().to_vec();
    for k in (0..image.len()).step_by(37) {
        let mut bad = image.clone();
        bad[k] ^= 0x10;
        let (p, source) = boot(&bad);
        assert!(
            (p == set(3) && source == Source::Stored) || p == NodeParams::DEFAULT,
            "byte {k}: {source:?}"
        );
    }
    // a record stored whole but of bytes that are no set
    let mut s = store(ImageFlash::erased(PAGES));
    block_on(s.save(&[1, 2, 3, 4, 5, 6, 7, 8])).unwrap();
    assert_eq!(
        boot(s.into_flash().image()),
        (NodeParams::DEFAULT, Source::Corrupt)
    );
}
