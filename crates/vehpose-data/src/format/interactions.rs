//! The two optional tables of a scene's [`Interactions`] (issue 30): `events/` (one row per
//! interaction event) and `vehicle_effects/` (one row per pedestrian, frame and horizon of
//! a non-zero vehicle effect). One row group per scene of the shard, like the other tables;
//! written only for shards with something to hold, so imported sets have neither.

use crate::error::{Error, Result};
use crate::interactions::{EffectEntry, EventKind, InteractionEvent, Interactions, VehicleEffects};
use crate::scene::Scene;
use arrow::array::{
    Array, ArrayRef, Float64Array, Int32Array, Int64Array, RecordBatch, StringArray, StringBuilder,
};
use arrow::datatypes::{DataType, Field, Schema, SchemaRef};
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;
use std::path::Path;
use std::sync::{Arc, LazyLock};

/// Folder (and file stem) of the events table.
pub const EVENTS: &str = "events";
/// Folder (and file stem) of the vehicle-effects table.
pub const VEHICLE_EFFECTS: &str = "vehicle_effects";

/// `scene_id`, `agent_id` (the pedestrian), `kind` ([`EventKind::name`]), `vehicle_id`
/// (nullable), `start_us`, `end_us`.
pub static EVENT_SCHEMA: LazyLock<SchemaRef> = LazyLock::new(|| {
    Arc::new(Schema::new(vec![
        Field::new("scene_id", DataType::Utf8, false),
        Field::new("agent_id", DataType::Utf8, false),
        Field::new("kind", DataType::Utf8, false),
        Field::new("vehicle_id", DataType::Utf8, true),
        Field::new("start_us", DataType::Int64, false),
        Field::new("end_us", DataType::Int64, false),
    ]))
});

/// `scene_id`, `timestamp_us` (the frame the vehicles are removed at), `agent_id` (the
/// pedestrian), `horizon` (future frames after it, 1..=H), `dx`, `dy`, `dz` (pelvis with
/// minus without the vehicles, m), `cause_id` (nullable), `cause_m`.
pub static EFFECT_SCHEMA: LazyLock<SchemaRef> = LazyLock::new(|| {
    Arc::new(Schema::new(vec![
        Field::new("scene_id", DataType::Utf8, false),
        Field::new("timestamp_us", DataType::Int64, false),
        Field::new("agent_id", DataType::Utf8, false),
        Field::new("horizon", DataType::Int32, false),
        Field::new("dx", DataType::Float64, false),
        Field::new("dy", DataType::Float64, false),
        Field::new("dz", DataType::Float64, false),
        Field::new("cause_id", DataType::Utf8, true),
        Field::new("cause_m", DataType::Float64, false),
    ]))
});

fn strings<'a>(values: impl Iterator<Item = Option<&'a str>>) -> ArrayRef {
    let mut b = StringBuilder::new();
    for v in values {
        b.append_option(v);
    }
    Arc::new(b.finish())
}

/// The events table's columns for one scene.
pub(crate) fn event_columns(scene: &Scene) -> Vec<ArrayRef> {
    let ev = &scene.interactions.events;
    vec![
        strings(ev.iter().map(|_| Some(scene.id.as_str()))),
        strings(ev.iter().map(|e| Some(e.pedestrian.as_str()))),
        strings(ev.iter().map(|e| Some(e.kind.name()))),
        strings(ev.iter().map(|e| e.vehicle.as_deref())),
        Arc::new(Int64Array::from_iter_values(ev.iter().map(|e| e.start_us))),
        Arc::new(Int64Array::from_iter_values(ev.iter().map(|e| e.end_us))),
    ]
}

/// The vehicle-effects table's columns for one scene (empty without effects).
pub(crate) fn effect_columns(scene: &Scene) -> Vec<ArrayRef> {
    let empty = VehicleEffects::default();
    let fx = scene.interactions.effects.as_ref().unwrap_or(&empty);
    let rows: Vec<(&EffectEntry, usize)> = fx
        .entries
        .iter()
        .flat_map(|e| (0..e.delta.len()).map(move |h| (e, h)))
        .collect();
    let axis = |a: usize| -> ArrayRef {
        Arc::new(Float64Array::from_iter_values(
            rows.iter().map(|(e, h)| e.delta[*h][a]),
        ))
    };
    vec![
        strings(rows.iter().map(|_| Some(scene.id.as_str()))),
        Arc::new(Int64Array::from_iter_values(
            rows.iter().map(|(e, _)| scene.timestamps_us[e.frame]),
        )),
        strings(rows.iter().map(|(e, _)| Some(e.pedestrian.as_str()))),
        Arc::new(Int32Array::from_iter_values(
            rows.iter().map(|(_, h)| *h as i32 + 1),
        )),
        axis(0),
        axis(1),
        axis(2),
        strings(rows.iter().map(|(e, _)| e.cause.as_deref())),
        Arc::new(Float64Array::from_iter_values(
            rows.iter().map(|(e, _)| e.cause_m),
        )),
    ]
}

/// The rows of row group `rg` of `path`, checked against `schema`'s column names and types.
fn read_row_group(path: &Path, rg: usize, schema: &SchemaRef) -> Result<Vec<RecordBatch>> {
    let fmt = |e: &dyn std::fmt::Display| Error::Format {
        path: path.to_path_buf(),
        message: e.to_string(),
    };
    let file = std::fs::File::open(path).map_err(|e| Error::io(path, e))?;
    let builder = ParquetRecordBatchReaderBuilder::try_new(file).map_err(|e| fmt(&e))?;
    let groups = builder.metadata().num_row_groups();
    if rg >= groups {
        return Err(Error::schema(
            path,
            format!("has {groups} row groups; the manifest places a scene in row group {rg}"),
        ));
    }
    for f in schema.fields() {
        match builder.schema().field_with_name(f.name()) {
            Ok(g) if g.data_type() == f.data_type() => {}
            Ok(g) => {
                return Err(Error::schema(
                    path,
                    format!(
                        "column {:?} is {}, expected {}",
                        f.name(),
                        g.data_type(),
                        f.data_type()
                    ),
                ));
            }
            Err(_) => {
                return Err(Error::schema(path, format!("has no column {:?}", f.name())));
            }
        }
    }
    builder
        .with_row_groups(vec![rg])
        .build()
        .map_err(|e| fmt(&e))?
        .map(|b| b.map_err(|e| fmt(&e)))
        .collect()
}

fn column<'a, T: 'static>(batch: &'a RecordBatch, name: &str) -> &'a T {
    batch
        .column_by_name(name)
        .and_then(|c| c.as_any().downcast_ref::<T>())
        .expect("schema checked")
}

/// Reads the interactions of `scene` (its tracks and time base already read) from row group
/// `rg` of the `events` and `effects` files, with `horizon` the manifest's effect horizon
/// (`None`: not computed). Every row is checked: the scene id, a known kind, tracks of the
/// scene, a frame of its time base, consecutive horizons, finite values.
pub(crate) fn read_interactions(
    scene: &Scene,
    events: Option<&Path>,
    effects: Option<&Path>,
    rg: usize,
    horizon: Option<usize>,
) -> Result<Interactions> {
    let peds: std::collections::HashSet<&str> =
        scene.pedestrians.iter().map(|t| t.id.as_str()).collect();
    let vehs: std::collections::HashSet<&str> =
        scene.vehicles.iter().map(|t| t.id.as_str()).collect();
    let mut out = Interactions::default();
    let mut row = 0usize;
    let record = |path: &Path, row: usize, m: String| {
        Error::record(path, format!("row {row} of scene {:?}", scene.id), m)
    };
    // What is wrong with row `r`'s scene and pedestrian, if anything (both tables).
    let foreign = |sid: &StringArray, agent: &StringArray, r: usize| -> Option<String> {
        if sid.is_null(r) || sid.value(r) != scene.id {
            return Some("belongs to another scene".into());
        }
        (agent.is_null(r) || !peds.contains(agent.value(r))).then(|| {
            format!(
                "pedestrian {:?} is not a track of the scene",
                agent.value(r)
            )
        })
    };
    if let Some(path) = events {
        for batch in read_row_group(path, rg, &EVENT_SCHEMA)? {
            let sid = column::<StringArray>(&batch, "scene_id");
            let agent = column::<StringArray>(&batch, "agent_id");
            let kind = column::<StringArray>(&batch, "kind");
            let veh = column::<StringArray>(&batch, "vehicle_id");
            let start = column::<Int64Array>(&batch, "start_us");
            let end = column::<Int64Array>(&batch, "end_us");
            for r in 0..batch.num_rows() {
                let bad = |m: String| Err(record(path, row, m));
                if let Some(m) = foreign(sid, agent, r) {
                    return bad(m);
                }
                let Some(k) = (!kind.is_null(r))
                    .then(|| EventKind::parse(kind.value(r)))
                    .flatten()
                else {
                    return bad(format!(
                        "kind {:?} is none of {}",
                        kind.value(r),
                        EventKind::ALL.map(EventKind::name).join(", ")
                    ));
                };
                let vehicle = (!veh.is_null(r)).then(|| veh.value(r).to_string());
                if let Some(v) = &vehicle
                    && !vehs.contains(v.as_str())
                {
                    return bad(format!("vehicle {v:?} is not a track of the scene"));
                }
                if start.is_null(r) || end.is_null(r) || end.value(r) < start.value(r) {
                    return bad("ends before it starts".into());
                }
                out.events.push(InteractionEvent {
                    pedestrian: agent.value(r).to_string(),
                    kind: k,
                    vehicle,
                    start_us: start.value(r),
                    end_us: end.value(r),
                });
                row += 1;
            }
        }
    }
    let Some(horizon) = horizon else {
        return Ok(out);
    };
    let mut fx = VehicleEffects {
        horizon,
        entries: Vec::new(),
    };
    if let Some(path) = effects {
        row = 0;
        for batch in read_row_group(path, rg, &EFFECT_SCHEMA)? {
            let sid = column::<StringArray>(&batch, "scene_id");
            let ts = column::<Int64Array>(&batch, "timestamp_us");
            let agent = column::<StringArray>(&batch, "agent_id");
            let h = column::<Int32Array>(&batch, "horizon");
            let d: [&Float64Array; 3] = [
                column(&batch, "dx"),
                column(&batch, "dy"),
                column(&batch, "dz"),
            ];
            let cause = column::<StringArray>(&batch, "cause_id");
            let cause_m = column::<Float64Array>(&batch, "cause_m");
            for r in 0..batch.num_rows() {
                let bad = |m: String| Err(record(path, row, m));
                if let Some(m) = foreign(sid, agent, r) {
                    return bad(m);
                }
                let Ok(frame) = scene.timestamps_us.binary_search(&ts.value(r)) else {
                    return bad(format!(
                        "timestamp {} µs is not a frame of the scene",
                        ts.value(r)
                    ));
                };
                let value: [f64; 3] = std::array::from_fn(|a| d[a].value(r));
                if value.iter().any(|v| !v.is_finite()) || !cause_m.value(r).is_finite() {
                    return bad("a value is not finite".into());
                }
                let c = (!cause.is_null(r)).then(|| cause.value(r).to_string());
                if let Some(v) = &c
                    && !vehs.contains(v.as_str())
                {
                    return bad(format!("cause {v:?} is not a vehicle track of the scene"));
                }
                let hz = h.value(r);
                let continues = fx.entries.last().is_some_and(|e: &EffectEntry| {
                    e.pedestrian == agent.value(r) && e.frame == frame && e.delta.len() < horizon
                });
                if continues {
                    let e = fx.entries.last_mut().expect("continues");
                    if hz as usize != e.delta.len() + 1 {
                        return bad(format!("horizon {hz} follows {}", e.delta.len()));
                    }
                    e.delta.push(value);
                } else {
                    if let Some(e) = fx.entries.last()
                        && e.delta.len() != horizon
                    {
                        return bad(format!(
                            "the entry before has {} of the {horizon} horizons",
                            e.delta.len()
                        ));
                    }
                    if hz != 1 {
                        return bad(format!("an entry starts at horizon {hz}, not 1"));
                    }
                    if frame + horizon >= scene.num_frames() {
                        return bad(format!(
                            "frame {frame} has fewer than {horizon} frames after it"
                        ));
                    }
                    fx.entries.push(EffectEntry {
                        pedestrian: agent.value(r).to_string(),
                        frame,
                        delta: vec![value],
                        cause: c,
                        cause_m: cause_m.value(r),
                    });
                }
                row += 1;
            }
        }
        if let Some(e) = fx.entries.last()
            && e.delta.len() != horizon
        {
            return Err(record(
                path,
                row,
                format!(
                    "the last entry has {} of the {horizon} horizons",
                    e.delta.len()
                ),
            ));
        }
    }
    out.effects = Some(fx);
    Ok(out)
}
