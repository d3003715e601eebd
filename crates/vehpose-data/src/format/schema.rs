//! Column names and types of the three tables, the schemas the writer uses, and the
//! resolution of a file's schema into column positions for the reader (which accepts a few
//! layouts other tools write: Float32 values, large/view strings, integer ids, a `joints`
//! list column).

use crate::error::{Error, Result};
use crate::skeleton::{NUM_JOINTS, Skeleton};
use arrow::datatypes::{DataType, Field, Schema, SchemaRef, TimeUnit};
use std::path::Path;
use std::sync::{Arc, LazyLock};

/// Scene id column (all tables).
pub const SCENE_ID: &str = "scene_id";
/// Timestamp column, integer microseconds (all tables).
pub const TIMESTAMP_US: &str = "timestamp_us";
/// Agent (track) id column (pedestrians and vehicles).
pub const AGENT_ID: &str = "agent_id";
/// Vehicle category column (optional, nullable).
pub const CATEGORY: &str = "category";
/// Alternative pedestrian layout: one list column of 45 values (joint-major, x y z).
pub const JOINTS_LIST: &str = "joints";
/// Number of coordinate values of a pose.
pub use crate::skeleton::POSE_VALUES;
/// The vehicle box columns, in [`VehicleBox`](crate::VehicleBox) field order.
pub const BOX_COLUMNS: [&str; 7] = [
    "center_x", "center_y", "center_z", "length", "width", "height", "heading",
];
const AXES: [&str; 3] = ["x", "y", "z"];

/// The 45 joint coordinate column names of the SPEC §1 skeleton, joint-major (`pelvis_x`,
/// `pelvis_y`, `pelvis_z`, `left_hip_x`, ...); [`joint_columns`] gives any skeleton's.
pub static JOINT_COLUMNS: LazyLock<Vec<String>> = LazyLock::new(|| columns_of(Skeleton::Mrt));
static SKELMO_JOINT_COLUMNS: LazyLock<Vec<String>> = LazyLock::new(|| columns_of(Skeleton::Skelmo));

fn columns_of(skeleton: Skeleton) -> Vec<String> {
    skeleton
        .joint_names()
        .iter()
        .flat_map(|j| AXES.iter().map(move |a| format!("{j}_{a}")))
        .collect()
}

/// The 45 joint coordinate column names of `skeleton`, joint-major: the columns name the
/// joints, so a file says which skeleton it holds.
pub fn joint_columns(skeleton: Skeleton) -> &'static [String] {
    match skeleton {
        Skeleton::Mrt => &JOINT_COLUMNS,
        Skeleton::Skelmo => &SKELMO_JOINT_COLUMNS,
    }
}

/// The tables of a scene set. `BoxTracks` (road users with a box but no skeleton) is
/// optional: a shard without the file has no such tracks, so sets written before it
/// existed read as before.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Table {
    Pedestrians,
    Vehicles,
    Frames,
    BoxTracks,
}

impl Table {
    /// All tables, in manifest (hash) order; the index of a table here is its position in
    /// per-table arrays.
    pub const ALL: [Table; 4] = [
        Table::Pedestrians,
        Table::Vehicles,
        Table::Frames,
        Table::BoxTracks,
    ];

    /// The table's folder (sharded layout) and file stem (single-file layout).
    pub fn name(self) -> &'static str {
        match self {
            Table::Pedestrians => "pedestrians",
            Table::Vehicles => "vehicles",
            Table::Frames => "frames",
            Table::BoxTracks => "box_tracks",
        }
    }

    /// Position in [`Table::ALL`].
    pub fn index(self) -> usize {
        self as usize
    }

    /// Whether the table holds boxes (vehicles and box-only tracks share one layout).
    pub fn has_boxes(self) -> bool {
        matches!(self, Table::Vehicles | Table::BoxTracks)
    }
}

/// Schema the writer uses for the pedestrians table of the SPEC §1 skeleton: no nulls (an
/// absent pose is no row); [`pedestrian_schema`] gives any skeleton's.
pub static PEDESTRIAN_SCHEMA: LazyLock<SchemaRef> =
    LazyLock::new(|| pedestrian_schema_of(Skeleton::Mrt));
static SKELMO_PEDESTRIAN_SCHEMA: LazyLock<SchemaRef> =
    LazyLock::new(|| pedestrian_schema_of(Skeleton::Skelmo));

fn pedestrian_schema_of(skeleton: Skeleton) -> SchemaRef {
    let mut fields = key_fields(true);
    fields.extend(
        joint_columns(skeleton)
            .iter()
            .map(|c| Field::new(c, DataType::Float64, false)),
    );
    Arc::new(Schema::new(fields))
}

/// The pedestrians table's schema for `skeleton`.
pub fn pedestrian_schema(skeleton: Skeleton) -> SchemaRef {
    match skeleton {
        Skeleton::Mrt => PEDESTRIAN_SCHEMA.clone(),
        Skeleton::Skelmo => SKELMO_PEDESTRIAN_SCHEMA.clone(),
    }
}

/// Schema the writer uses for the vehicles table.
pub static VEHICLE_SCHEMA: LazyLock<SchemaRef> = LazyLock::new(|| {
    let mut fields = key_fields(true);
    fields.push(Field::new(CATEGORY, DataType::Utf8, true));
    fields.extend(
        BOX_COLUMNS
            .iter()
            .map(|c| Field::new(*c, DataType::Float64, false)),
    );
    Arc::new(Schema::new(fields))
});

/// Schema the writer uses for the box-only tracks table: the vehicles table's columns, the
/// category (`pedestrian`, `cyclist`) telling what the box is.
pub static BOX_TRACK_SCHEMA: LazyLock<SchemaRef> = LazyLock::new(|| VEHICLE_SCHEMA.clone());

/// Schema the writer uses for the frames table.
pub static FRAME_SCHEMA: LazyLock<SchemaRef> =
    LazyLock::new(|| Arc::new(Schema::new(key_fields(false))));

fn key_fields(agent: bool) -> Vec<Field> {
    let mut f = vec![
        Field::new(SCENE_ID, DataType::Utf8, false),
        Field::new(TIMESTAMP_US, DataType::Int64, false),
    ];
    if agent {
        f.push(Field::new(AGENT_ID, DataType::Utf8, false));
    }
    f
}

/// Where the joint coordinates of a pedestrians file are.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum JointColumns {
    /// 45 columns `<joint>_<axis>` of the skeleton whose joints they name, by column index,
    /// joint-major.
    Flat(Vec<usize>, Skeleton),
    /// One `joints` list column (fixed-size or variable, 45 values per row).
    List(usize),
}

/// Column positions of one file's table, resolved and type-checked against its schema.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Layout {
    pub scene_id: usize,
    pub timestamp: usize,
    /// `None` for the frames table.
    pub agent_id: Option<usize>,
    /// Pedestrians only.
    pub joints: Option<JointColumns>,
    /// Vehicles and box tracks: the category column if the file has one.
    pub category: Option<usize>,
    /// Vehicles and box tracks: the 7 box columns.
    pub boxes: Option<[usize; 7]>,
}

impl Layout {
    /// The skeleton a pedestrians file's column names give (`None` for other tables and for
    /// the `joints` list layout, whose values carry no names).
    pub fn skeleton(&self) -> Option<Skeleton> {
        match &self.joints {
            Some(JointColumns::Flat(_, sk)) => Some(*sk),
            _ => None,
        }
    }

    /// The key columns (scene id, timestamp, agent id): what a scan needs to read.
    pub fn key_columns(&self) -> Vec<usize> {
        let mut v = vec![self.scene_id, self.timestamp];
        v.extend(self.agent_id);
        v
    }
}

/// Checks `schema` (of the file at `path`) for `table` and returns its layout; errors name
/// the column, the expected and the found type.
pub fn resolve(path: &Path, table: Table, schema: &Schema) -> Result<Layout> {
    let find = |name: &str| schema.index_of(name).ok();
    let require = |name: &str, check: fn(&DataType) -> bool, expected: &str| -> Result<usize> {
        let Some(i) = find(name) else {
            let found: Vec<&str> = schema.fields().iter().map(|f| f.name().as_str()).collect();
            let shown = if found.len() > 12 {
                format!(
                    "{}, ... ({} more)",
                    found[..10].join(", "),
                    found.len() - 10
                )
            } else {
                found.join(", ")
            };
            return Err(Error::schema(
                path,
                format!(
                    "missing column `{name}` ({} table; columns found: {shown})",
                    table.name()
                ),
            ));
        };
        check_type(path, schema.field(i), check, expected)?;
        Ok(i)
    };
    let scene_id = require(SCENE_ID, is_id_type, "Utf8")?;
    let timestamp = require(TIMESTAMP_US, is_time_type, "Int64 (microseconds)")?;
    let mut layout = Layout {
        scene_id,
        timestamp,
        agent_id: None,
        joints: None,
        category: None,
        boxes: None,
    };
    match table {
        Table::Frames => {}
        Table::Pedestrians => {
            layout.agent_id = Some(require(AGENT_ID, is_id_type, "Utf8")?);
            layout.joints = Some(resolve_joints(path, schema)?);
        }
        Table::Vehicles | Table::BoxTracks => {
            layout.agent_id = Some(require(AGENT_ID, is_id_type, "Utf8")?);
            if let Some(i) = find(CATEGORY) {
                check_type(path, schema.field(i), is_id_type, "Utf8")?;
                layout.category = Some(i);
            }
            let mut boxes = [0; 7];
            for (k, name) in BOX_COLUMNS.iter().enumerate() {
                boxes[k] = require(name, is_float_type, "Float64 (or Float32)")?;
            }
            layout.boxes = Some(boxes);
        }
    }
    Ok(layout)
}

/// The joint columns of a pedestrians file: the 45 `<joint>_<axis>` columns of one skeleton
/// (which one the names say), or one `joints` list column.
fn resolve_joints(path: &Path, schema: &Schema) -> Result<JointColumns> {
    let found_of = |sk: Skeleton| -> Vec<Option<usize>> {
        joint_columns(sk)
            .iter()
            .map(|c| schema.index_of(c).ok())
            .collect()
    };
    let present_of = |f: &[Option<usize>]| f.iter().filter(|c| c.is_some()).count();
    let complete: Vec<Skeleton> = Skeleton::ALL
        .into_iter()
        .filter(|&sk| present_of(&found_of(sk)) == POSE_VALUES)
        .collect();
    if complete.len() > 1 {
        return Err(Error::schema(
            path,
            format!(
                "holds the joint columns of more than one skeleton ({}): which joints the \
                 values are is ambiguous",
                complete
                    .iter()
                    .map(|s| s.name())
                    .collect::<Vec<_>>()
                    .join(", ")
            ),
        ));
    }
    // The skeleton the columns are closest to (the SPEC §1 one on a tie), for the errors.
    let skeleton = complete.first().copied().unwrap_or_else(|| {
        Skeleton::ALL
            .into_iter()
            .rev()
            .max_by_key(|&sk| present_of(&found_of(sk)))
            .expect("two skeletons")
    });
    let names = joint_columns(skeleton);
    let found = found_of(skeleton);
    let present = present_of(&found);
    if present == 0 {
        if let Ok(i) = schema.index_of(JOINTS_LIST) {
            return joints_list(path, schema, i);
        }
        return Err(Error::schema(
            path,
            format!(
                "no joint columns: expected the {POSE_VALUES} columns {}, ... {} \
                 ({NUM_JOINTS} joints × x, y, z; or those of the {} skeleton, {}, ...) or one \
                 `{JOINTS_LIST}` list column",
                names[0],
                names[POSE_VALUES - 1],
                Skeleton::Skelmo,
                joint_columns(Skeleton::Skelmo)[21],
            ),
        ));
    }
    if present < POSE_VALUES {
        let complete = (0..NUM_JOINTS)
            .filter(|j| found[j * 3..j * 3 + 3].iter().all(Option::is_some))
            .count();
        let missing: Vec<&str> = names
            .iter()
            .zip(&found)
            .filter(|(_, f)| f.is_none())
            .map(|(c, _)| c.as_str())
            .collect();
        return Err(Error::schema(
            path,
            format!(
                "found {complete} of {NUM_JOINTS} joints of the {skeleton} skeleton ({present} of \
                 {POSE_VALUES} coordinate columns); missing column{} {}",
                if missing.len() > 1 { "s" } else { "" },
                missing
                    .iter()
                    .map(|c| format!("`{c}`"))
                    .collect::<Vec<_>>()
                    .join(", ")
            ),
        ));
    }
    let cols: Vec<usize> = found.into_iter().map(|c| c.expect("all present")).collect();
    for &i in &cols {
        check_type(path, schema.field(i), is_float_type, "Float64 (or Float32)")?;
    }
    Ok(JointColumns::Flat(cols, skeleton))
}

/// The `joints` list column at `i`, checked: a list of 45 floats per row.
fn joints_list(path: &Path, schema: &Schema, i: usize) -> Result<JointColumns> {
    let field = schema.field(i);
    let item = match field.data_type() {
        DataType::FixedSizeList(item, n) => {
            if *n as usize != POSE_VALUES {
                return Err(Error::schema(
                    path,
                    format!(
                        "column `{JOINTS_LIST}` is a fixed-size list of {n} values; \
                         expected {POSE_VALUES} ({NUM_JOINTS} joints × x, y, z)"
                    ),
                ));
            }
            item
        }
        DataType::List(item) | DataType::LargeList(item) => item,
        other => {
            return Err(Error::schema(
                path,
                format!(
                    "column `{JOINTS_LIST}`: expected a list of {POSE_VALUES} Float64, \
                     found {other}"
                ),
            ));
        }
    };
    if !is_float_type(item.data_type()) {
        return Err(Error::schema(
            path,
            format!(
                "column `{JOINTS_LIST}`: expected list items Float64 (or Float32), found {}",
                item.data_type()
            ),
        ));
    }
    Ok(JointColumns::List(i))
}

fn check_type(path: &Path, field: &Field, ok: fn(&DataType) -> bool, expected: &str) -> Result<()> {
    if ok(field.data_type()) {
        Ok(())
    } else {
        Err(Error::schema(
            path,
            format!(
                "column `{}`: expected {expected}, found {}",
                field.name(),
                field.data_type()
            ),
        ))
    }
}

/// Id columns: strings of any width or dictionary-encoded, or integers (read as their
/// decimal text).
fn is_id_type(t: &DataType) -> bool {
    match t {
        DataType::Utf8 | DataType::LargeUtf8 | DataType::Utf8View => true,
        DataType::Dictionary(_, v) => is_id_type(v),
        t => t.is_integer(),
    }
}

/// Timestamps: integers (microseconds) or an Arrow microsecond timestamp.
fn is_time_type(t: &DataType) -> bool {
    (t.is_integer() && *t != DataType::UInt64)
        || matches!(t, DataType::Timestamp(TimeUnit::Microsecond, _))
}

/// Coordinates: Float64, or Float32/Float16 (upcast exactly to f64).
fn is_float_type(t: &DataType) -> bool {
    matches!(t, DataType::Float64 | DataType::Float32 | DataType::Float16)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn joint_columns_are_joint_major() {
        assert_eq!(JOINT_COLUMNS.len(), 45);
        assert_eq!(
            &JOINT_COLUMNS[..4],
            ["pelvis_x", "pelvis_y", "pelvis_z", "left_hip_x"]
        );
        assert_eq!(JOINT_COLUMNS[44], "right_wrist_z");
        assert_eq!(PEDESTRIAN_SCHEMA.fields().len(), 48);
        assert_eq!(VEHICLE_SCHEMA.fields().len(), 11);
    }

    #[test]
    fn writer_schemas_resolve() {
        let p = Path::new("x.parquet");
        let l = resolve(p, Table::Pedestrians, &PEDESTRIAN_SCHEMA).unwrap();
        assert_eq!(
            l.joints,
            Some(JointColumns::Flat((3..48).collect(), Skeleton::Mrt))
        );
        let l = resolve(p, Table::Vehicles, &VEHICLE_SCHEMA).unwrap();
        assert_eq!(l.category, Some(3));
        assert_eq!(l.boxes, Some([4, 5, 6, 7, 8, 9, 10]));
        assert!(resolve(p, Table::Frames, &FRAME_SCHEMA).is_ok());
    }
}
