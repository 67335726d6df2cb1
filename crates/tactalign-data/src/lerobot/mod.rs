//! LeRobot v3.0 datasets on disk (SPEC 3 "Data").
//!
//! ```text
//! DIR/meta/info.json                          schema, fps, our `tactalign` block
//! DIR/meta/stats.json                         min, max, mean, std, count per feature
//! DIR/meta/tasks.parquet                      task_index -> task string (pandas index)
//! DIR/meta/episodes/chunk-000/file-000.parquet  one row per episode (+ `tactalign/*`)
//! DIR/data/chunk-CCC/file-FFF.parquet         one row per frame
//! ```

pub(crate) mod read;
pub mod schema;
mod stats;
mod write;

pub use read::{TIMESTAMP_TOLERANCE_S, read_dataset, read_info, read_spec, read_task_names};
pub use schema::{FeatureInfo, InfoJson, TactalignInfo};
pub use stats::{FeatureStats, StatsAccumulator};
pub use write::{WriteOptions, feature_schema, write_dataset};
