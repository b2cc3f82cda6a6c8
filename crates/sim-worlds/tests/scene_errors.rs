//! A malformed scene file per kind of mistake gets an error naming the file and the field.

use sim_worlds::scene::{Scene, SceneError};

const GOOD: &str = r#"
name = "t"
[bounds]
min = [0.0, 0.0]
max = [3.0, 3.0]
[floor]
material = "m"
[[materials]]
name = "m"
kind = "checker"
color = [0.5, 0.5, 0.5]
[[objects]]
name = "o"
shape = "box"
size = [1.0, 1.0, 1.0]
position = [1.0, 1.0, 0.5]
material = "m"
[[lights]]
kind = "directional"
direction = [0.0, 0.0, -1.0]
intensity = 0.5
[[spawn]]
name = "robot"
min = [0.2, 0.2]
max = [2.8, 2.8]
"#;

fn err(text: &str) -> String {
    match Scene::from_toml_str(text, "bad_scene.toml") {
        Ok(_) => panic!("accepted a malformed scene:\n{text}"),
        Err(e) => e.to_string(),
    }
}

fn expect(text: &str, needles: &[&str]) {
    let msg = err(text);
    assert!(msg.starts_with("bad_scene.toml:"), "message does not name the file: {msg}");
    for n in needles {
        assert!(msg.contains(n), "message `{msg}` lacks `{n}`");
    }
}

#[test]
fn the_good_scene_loads() {
    let s = Scene::from_toml_str(GOOD, "good.toml").unwrap();
    assert_eq!(s.objects.len(), 1);
    assert_eq!(s.materials[0].name, "m");
    assert_eq!(s.spawns[0].yaw, [-std::f32::consts::PI, std::f32::consts::PI]);
}

#[test]
fn toml_syntax_error() {
    let msg = err(&GOOD.replace("max = [3.0, 3.0]", "max = [3.0, 3.0"));
    assert!(msg.contains("bad_scene.toml") && msg.contains("TOML"), "{msg}");
}

#[test]
fn unknown_field_is_named() {
    expect(&GOOD.replace("shape = \"box\"", "shape = \"box\"\ncolour = 3"), &["colour"]);
}

#[test]
fn wrong_type_is_reported() {
    expect(&GOOD.replace("intensity = 0.5", "intensity = \"bright\""), &["intensity"]);
}

#[test]
fn unknown_shape() {
    expect(&GOOD.replace("shape = \"box\"", "shape = \"cone\""), &["objects[0].shape", "cone"]);
}

#[test]
fn missing_size() {
    expect(&GOOD.replace("size = [1.0, 1.0, 1.0]\n", ""), &["objects[0].size"]);
}

#[test]
fn field_of_another_shape() {
    expect(
        &GOOD.replace("size = [1.0, 1.0, 1.0]", "size = [1.0, 1.0, 1.0]\nradius = 0.3"),
        &["objects[0].radius"],
    );
}

#[test]
fn non_positive_size() {
    expect(&GOOD.replace("size = [1.0, 1.0, 1.0]", "size = [1.0, -1.0, 1.0]"), &["objects[0].size", "-1"]);
}

#[test]
fn capsule_too_short() {
    let t = GOOD.replace(
        "shape = \"box\"\nsize = [1.0, 1.0, 1.0]",
        "shape = \"capsule\"\nradius = 0.5\nheight = 0.6",
    );
    expect(&t, &["objects[0].height", "2·radius"]);
}

#[test]
fn unknown_material_reference() {
    expect(
        &GOOD.replace(
            "position = [1.0, 1.0, 0.5]\nmaterial = \"m\"",
            "position = [1.0, 1.0, 0.5]\nmaterial = \"steel\"",
        ),
        &["objects[0].material", "steel"],
    );
}

#[test]
fn unknown_floor_material() {
    expect(
        &GOOD.replace("[floor]\nmaterial = \"m\"", "[floor]\nmaterial = \"grass\""),
        &["floor.material", "grass"],
    );
}

#[test]
fn duplicate_material() {
    let t = GOOD.replace(
        "[[objects]]",
        "[[materials]]\nname = \"m\"\nkind = \"flat\"\ncolor = [0.1, 0.1, 0.1]\n[[objects]]",
    );
    expect(&t, &["materials[1].name", "twice"]);
}

#[test]
fn unknown_material_kind() {
    expect(&GOOD.replace("kind = \"checker\"", "kind = \"marble\""), &["materials[0].kind", "marble"]);
}

#[test]
fn colour_out_of_range() {
    expect(
        &GOOD.replace("color = [0.5, 0.5, 0.5]", "color = [0.5, 1.5, 0.5]"),
        &["materials[0].color", "[0, 1]"],
    );
}

#[test]
fn inverted_bounds() {
    expect(&GOOD.replace("max = [3.0, 3.0]", "max = [-3.0, 3.0]"), &["bounds"]);
}

#[test]
fn spawn_outside_bounds() {
    expect(&GOOD.replace("max = [2.8, 2.8]", "max = [3.8, 2.8]"), &["spawn[0]", "bounds"]);
}

#[test]
fn unknown_light_kind_and_missing_direction() {
    expect(&GOOD.replace("kind = \"directional\"", "kind = \"spot\""), &["lights[0].kind", "spot"]);
    expect(&GOOD.replace("direction = [0.0, 0.0, -1.0]\n", ""), &["lights[0].direction"]);
    expect(
        &GOOD.replace("direction = [0.0, 0.0, -1.0]", "direction = [0.0, 0.0, 0.0]"),
        &["lights[0].direction"],
    );
}

#[test]
fn non_finite_number() {
    expect(
        &GOOD.replace("position = [1.0, 1.0, 0.5]", "position = [1.0, nan, 0.5]"),
        &["objects[0].position"],
    );
}

#[test]
fn missing_file_names_the_path() {
    match Scene::load("/nonexistent/dir/room.toml") {
        Err(e @ SceneError::Io { .. }) => assert!(e.to_string().contains("/nonexistent/dir/room.toml")),
        other => panic!("expected an I/O error, got {other:?}"),
    }
}

#[test]
fn shipped_scenes_load() {
    let room = Scene::builtin("miro_room").unwrap();
    assert_eq!(room.bounds.size(), glam::Vec2::new(7.0, 9.0));
    let walls = room.objects.iter().filter(|o| o.name.starts_with("wall")).count();
    assert_eq!(walls, 4);
    assert!(room.objects.len() - walls >= 6, "at least six pieces of furniture");
    // every surface of the stereo scenes is textured
    for s in [&room, &Scene::builtin("miro_arena").unwrap()] {
        for o in &s.objects {
            assert_ne!(
                s.materials[o.material].pattern,
                sim_worlds::scene::Pattern::Flat,
                "{} is untextured",
                o.name
            );
        }
    }
    let arena = Scene::builtin("miro_arena").unwrap();
    assert_eq!(arena.bounds.size(), glam::Vec2::new(3.0, 3.0));
    let brabo = Scene::builtin("brabo_workspace").unwrap();
    let g = brabo.grid.unwrap();
    assert_eq!((g.rows, g.cols, g.cell), (7, 10, 0.018));
    assert_eq!(brabo.objects.iter().filter(|o| o.tag.as_deref() == Some("obstacle")).count(), 2);
}

/// The scenes compiled into the library are exactly the files of `assets/scenes/`: none missing,
/// none extra, the same bytes (a scene added to the folder but not to the table fails here).
#[test]
fn builtin_scenes_are_the_asset_folder_byte_for_byte() {
    use sim_worlds::scene::BUILTIN_SCENES;
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets/scenes");
    let mut on_disk: Vec<(String, String)> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "toml"))
        .map(|p| {
            (p.file_stem().unwrap().to_string_lossy().into_owned(), std::fs::read_to_string(&p).unwrap())
        })
        .collect();
    on_disk.sort();
    let mut compiled: Vec<(String, String)> =
        BUILTIN_SCENES.iter().map(|(n, t)| (n.to_string(), t.to_string())).collect();
    compiled.sort();
    let names = |v: &[(String, String)]| v.iter().map(|(n, _)| n.clone()).collect::<Vec<_>>();
    assert_eq!(names(&compiled), names(&on_disk), "BUILTIN_SCENES against {}", dir.display());
    for ((name, text), (_, file)) in compiled.iter().zip(&on_disk) {
        assert!(text == file, "{name}: the compiled text differs from the file");
    }
    // every one of them parses as a scene or as a course
    for (name, _) in &compiled {
        let scene = Scene::builtin(name);
        let course = sim_worlds::uav::Course::builtin(name);
        assert!(scene.is_ok() || course.is_ok(), "{name}: {scene:?} / {course:?}");
    }
}

#[test]
fn an_unknown_builtin_scene_names_itself_and_the_known_ones() {
    match Scene::builtin("miro_rooom") {
        Err(e @ SceneError::UnknownBuiltin { .. }) => {
            let m = e.to_string();
            assert!(m.contains("`miro_rooom`") && m.contains("miro_room") && m.contains("uav_train"), "{m}");
        }
        other => panic!("expected UnknownBuiltin, got {other:?}"),
    }
}
