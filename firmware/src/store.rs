//! The stored parameter set: one record (`params::Record`: postcard, a layout code, a CRC-32)
//! under one key of a `sequential-storage` map on NOR flash, which keeps its items CRC-checked
//! and survives a power cut at any write (it appends; the last whole item wins). A restore
//! stores an empty item, a tombstone: the G4's flash, with ECC, cannot rewrite a word, which
//! `remove_item` would need.
//!
//! Its operations are async (sequential-storage's flash traits are): the board runs them in a
//! thread-mode task, firmware-host blocks on them between its periods, never inside
//! `App::tick_into`. [`run_job`] carries out the [`Job`] the dictionary leaves.

use crate::od::{Done, Job, RecordBytes, Server, Source, StoreFault};
use crate::params::{NodeParams, RECORD_MAX};
use embedded_storage_async::nor_flash::NorFlash;
use sequential_storage::cache::Cache;
use sequential_storage::map::{MapConfig, MapStorage};

/// The map's one key.
const SET_KEY: u8 = 1;

/// A buffer for one item: the key, the record, the map's item header, rounded to words.
const ITEM_BUF: usize = RECORD_MAX + 32;

type Map<F> = MapStorage<
    u8,
    F,
    Cache<
        sequential_storage::cache::Uncached,
        sequential_storage::cache::Uncached,
        sequential_storage::cache::Uncached,
        u8,
    >,
>;

/// The parameter store on a flash range of at least two erase pages.
pub struct SetStore<F: NorFlash> {
    map: Map<F>,
    buf: [u8; ITEM_BUF],
}

impl<F: NorFlash> SetStore<F> {
    /// The store on `range` of `flash` (page-aligned, two pages or more: `MapConfig::try_new`).
    pub fn new(flash: F, range: core::ops::Range<u32>) -> Option<Self> {
        let config = MapConfig::try_new(range).ok()?;
        Some(Self {
            map: MapStorage::new(flash, config, Cache::new_uncached()),
            buf: [0; ITEM_BUF],
        })
    }

    /// The flash, back.
    pub fn into_flash(self) -> F {
        self.map.destroy().0
    }

    /// The stored record, if one is stored (a tombstone is none).
    pub async fn load(&mut self) -> Result<Option<RecordBytes>, StoreFault> {
        let item: Option<&[u8]> = self
            .map
            .fetch_item(&mut self.buf, &SET_KEY)
            .await
            .map_err(|_| StoreFault)?;
        Ok(item
            .filter(|b| !b.is_empty())
            .and_then(|b| RecordBytes::from_slice(b).ok()))
    }

    /// Stores `record` as the set.
    pub async fn save(&mut self, record: &[u8]) -> Result<(), StoreFault> {
        self.map
            .store_item(&mut self.buf, &SET_KEY, &record)
            .await
            .map_err(|_| StoreFault)
    }

    /// Stores the tombstone: no set.
    pub async fn erase(&mut self) -> Result<(), StoreFault> {
        let none: &[u8] = &[];
        self.map
            .store_item(&mut self.buf, &SET_KEY, &none)
            .await
            .map_err(|_| StoreFault)
    }
}

/// The set to boot with: the stored one if it is whole, of this build's layout and valid,
/// else the compiled-in defaults (over `base`'s read-only rows), and which it was.
pub async fn boot_set<F: NorFlash>(
    store: &mut SetStore<F>,
    base: &NodeParams,
) -> (NodeParams, Source) {
    match store.load().await {
        Ok(None) => (*base, Source::Defaults),
        Err(StoreFault) => (*base, Source::Unreadable),
        Ok(Some(bytes)) => match NodeParams::from_record(&bytes, base) {
            Ok(set) => (set, Source::Stored),
            Err(e) => (*base, Source::of(&e)),
        },
    }
}

/// Carries out the job the dictionary leaves, if any, and gives it the result (on the board in
/// the dictionary task, on a host between two periods).
pub async fn run_job<F: NorFlash>(od: &mut Server, store: &mut SetStore<F>) {
    let Some(job) = od.take_job() else {
        return;
    };
    let done = match job.compute(od.running()) {
        Some(done) => done,
        None => match job {
            Job::Save(set) => {
                let mut buf = [0; RECORD_MAX];
                Done::Stored(store.save(set.to_record(&mut buf)).await)
            }
            _ => Done::Stored(store.erase().await),
        },
    };
    od.job_done(done);
}
