//! Unit tests of the PLY reader and the `.npy` particle arrays.

use super::parse::header_err;
use super::*;

const HEAD: &str = "ply\nformat ascii 1.0\ncomment test\nelement vertex 2\nproperty float x\nproperty float y\nproperty float z\n";

#[test]
fn ascii_with_and_without_velocities() {
    let f = parse_ply(format!("{HEAD}end_header\n1 2 3\n4 5 6.5\n").as_bytes()).unwrap();
    assert_eq!(f.positions, vec![[1.0, 2.0, 3.0], [4.0, 5.0, 6.5]]);
    assert_eq!((f.velocities, f.ids), (None, None));
    let t = "ply\r\nformat ascii 1.0\r\nelement vertex 1\r\nproperty double vz\r\nproperty int id\r\nproperty float x\r\nproperty float y\r\nproperty float z\r\nproperty float vx\r\nproperty float vy\r\nend_header\r\n3 -7 1 2 3 1 2\r\n";
    let f = parse_ply(t.as_bytes()).unwrap();
    assert_eq!(f.positions, vec![[1.0, 2.0, 3.0]]);
    assert_eq!(f.velocities, Some(vec![[1.0, 2.0, 3.0]]));
    assert_eq!(f.ids, Some(vec![-7]));
}

/// A binary file with every scalar type, a list property in the vertex and a face
/// element before it, in either byte order.
fn binary(be: bool, n: usize) -> Vec<u8> {
    let fmt = if be { "big" } else { "little" };
    let mut b = format!(
        "ply\nformat binary_{fmt}_endian 1.0\nelement face 1\nproperty list uchar int vertex_indices\nelement vertex {n}\nproperty double x\nproperty float y\nproperty short z\nproperty uint id\nproperty list ushort float extra\nproperty char vx\nproperty uchar vy\nproperty int vz\nend_header\n"
    )
    .into_bytes();
    let put =
        |b: &mut Vec<u8>, le: &[u8], bev: &[u8]| b.extend_from_slice(if be { bev } else { le });
    macro_rules! p {
        ($v:expr) => {{
            let v = $v;
            put(&mut b, &v.to_le_bytes(), &v.to_be_bytes());
        }};
    }
    p!(3u8);
    for i in 0..3i32 {
        p!(i);
    }
    for i in 0..n {
        p!(i as f64 + 0.25);
        p!(-(i as f32));
        p!(i as i16 - 3);
        p!(1_000_000u32 + i as u32);
        p!(2u16);
        p!(9.0f32);
        p!(9.0f32);
        p!(-1i8);
        p!(200u8);
        p!(-70_000i32);
    }
    b
}

#[test]
fn binary_both_byte_orders_every_type_lists_and_other_elements() {
    for be in [false, true] {
        let f = parse_ply(&binary(be, 3)).unwrap();
        assert_eq!(f.len(), 3);
        assert_eq!(f.positions[2], [2.25, -2.0, -1.0]);
        assert_eq!(f.velocities.as_ref().unwrap()[1], [-1.0, 200.0, -70000.0]);
        assert_eq!(f.ids, Some(vec![1_000_000, 1_000_001, 1_000_002]));
    }
}

#[test]
fn truncated_trailing_and_malformed_files_are_typed_errors() {
    let good = binary(false, 3);
    for cut in [1, 10, 30] {
        let e = parse_ply(&good[..good.len() - cut]).unwrap_err();
        assert!(
            matches!(
                e,
                PlyError::Truncated {
                    index: 2,
                    count: 3,
                    ..
                }
            ),
            "{e}"
        );
    }
    let mut extra = good.clone();
    extra.extend_from_slice(&[0; 5]);
    assert_eq!(parse_ply(&extra), Err(PlyError::TrailingBytes(5)));
    let e = parse_ply(format!("{HEAD}end_header\n1 2 3\n4 5\n").as_bytes()).unwrap_err();
    assert!(matches!(e, PlyError::Truncated { index: 1, .. }), "{e}");
    let e = parse_ply(format!("{HEAD}end_header\n1 2 3\n4 5 six\n").as_bytes()).unwrap_err();
    assert_eq!(e.to_string(), "data line 10: `six` is not a valid float");
    let e = parse_ply(format!("{HEAD}end_header\n1 2 3\n4 5 6 7\n").as_bytes()).unwrap_err();
    assert!(matches!(e, PlyError::BadValue { line: 10, .. }), "{e}");
    let cases: [(&str, PlyError); 8] = [
        ("", PlyError::NotPly),
        ("PK\x03\x04 zip", PlyError::NotPly),
        ("ply\nformat ascii 1.0\nelement vertex 1\n", PlyError::NoEndHeader),
        ("ply\nelement vertex 0\nproperty float x\nend_header\n", PlyError::NoFormat),
        ("ply\nformat ascii 1.0\nelement face 0\nend_header\n", PlyError::NoVertex),
        (
            "ply\nformat ascii 1.0\nelement vertex 0\nproperty float x\nproperty float y\nend_header\n",
            PlyError::MissingProperty("z"),
        ),
        (
            "ply\nformat ascii 1.0\nelement vertex 0\nproperty float x\nproperty float y\nproperty float z\nproperty float vx\nend_header\n",
            PlyError::PartialVelocity("vx".into()),
        ),
        (
            "ply\nformat binary_middle_endian 1.0\nend_header\n",
            header_err(2, "unknown format `binary_middle_endian` (ascii, binary_little_endian, binary_big_endian)"),
        ),
    ];
    for (text, want) in cases {
        assert_eq!(parse_ply(text.as_bytes()), Err(want), "{text:?}");
    }
    for bad in [
        "ply\nformat ascii 1.0\nelement vertex -1\nend_header\n",
        "ply\nformat ascii 1.0\nproperty float x\nend_header\n",
        "ply\nformat ascii 1.0\nelement vertex 1\nproperty half x\nend_header\n",
        "ply\nformat ascii 2.0\nend_header\n",
        "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float x\nend_header\n",
        "ply\nformat ascii 1.0\nvertices 3\nend_header\n",
    ] {
        assert!(
            matches!(parse_ply(bad.as_bytes()), Err(PlyError::Header { .. })),
            "{bad:?}"
        );
    }
    // A count the file cannot hold is an error, not a huge allocation.
    let e = parse_ply(
        b"ply\nformat binary_little_endian 1.0\nelement vertex 4000000000000\nproperty float x\nproperty float y\nproperty float z\nend_header\n\0\0\0\0",
    )
    .unwrap_err();
    assert!(matches!(e, PlyError::Truncated { index: 0, .. }), "{e}");
    let e = parse_ply(b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nproperty float z\nproperty float id\nend_header\n1 2 3 0.5\n").unwrap_err();
    assert_eq!(
        e,
        PlyError::BadId {
            index: 0,
            value: 0.5
        }
    );
    let e = parse_ply(b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nproperty float z\nproperty uchar id\nend_header\n1 2 3 256\n").unwrap_err();
    assert!(matches!(e, PlyError::BadValue { ty: "uchar", .. }), "{e}");
}

#[test]
fn npy_shapes() {
    use ndarray::{ArrayD, IxDyn};
    let a = NpyArray::F64(
        ArrayD::from_shape_vec(IxDyn(&[2, 6]), (0..12).map(f64::from).collect()).unwrap(),
    );
    let f = frame_from_npy(&a).unwrap();
    assert_eq!(f.positions, vec![[0.0, 1.0, 2.0], [6.0, 7.0, 8.0]]);
    assert_eq!(f.velocities, Some(vec![[3.0, 4.0, 5.0], [9.0, 10.0, 11.0]]));
    let a = NpyArray::F32(ArrayD::from_shape_vec(IxDyn(&[0, 3]), vec![]).unwrap());
    assert_eq!(frame_from_npy(&a).unwrap().len(), 0);
    for shape in [vec![4, 4], vec![12], vec![2, 2, 3]] {
        let n = shape.iter().product();
        let a = NpyArray::F32(ArrayD::from_shape_vec(IxDyn(&shape), vec![0.0; n]).unwrap());
        assert!(frame_from_npy(&a).is_err(), "{shape:?}");
    }
}

/// The files `run` writes read back through the reader `enhance` uses: ids, positions and
/// velocities, y-up and z-up ((x, y, z) → (x, −z, y)), the interop columns skipped.
#[test]
fn written_fluid_and_diffuse_files_read_back_with_ids_and_up_z() {
    let t = tempfile::tempdir().unwrap();
    let (pos, vel) = ([[1.0, 2.0, 3.0], [0.5, 0.25, -4.0]], [[0.1, 0.2, 0.3]; 2]);
    for z_up in [false, true] {
        let path = t.path().join(format!("fluid_{z_up}.ply"));
        write_fluid_ply(&path, &pos, &vel, &[7, 3], 0.01, z_up).unwrap();
        let b = std::fs::read(&path).unwrap();
        assert_eq!(
            b.len() - b.windows(11).position(|w| w == b"end_header\n").unwrap() - 11,
            2 * FLUID_VERTEX_BYTES
        );
        let f = read_particles(&path).unwrap();
        assert_eq!(f.ids, Some(vec![7, 3]));
        if z_up {
            assert_eq!(f.positions, vec![[1.0, -3.0, 2.0], [0.5, 4.0, 0.25]]);
            assert_eq!(f.velocities, Some(vec![[0.1, -0.3, 0.2]; 2]));
        } else {
            assert_eq!(f.positions, pos.to_vec());
            assert_eq!(f.velocities, Some(vel.to_vec()));
        }
    }
    let p = spindrift_cpu::diffuse::DiffuseParticle::new(
        Vec3::new(1.0, 2.0, 3.0),
        Vec3::new(0.0, 1.0, 0.0),
        2.0,
        spindrift_cpu::diffuse::Class::Foam,
    );
    let mut tags = DiffuseTags::default();
    tags.born(3);
    let path = t.path().join("diffuse.ply");
    let opt = diffuse_ply_options([0.5, 1.0, 2.0], 0.02, crate::scene::Up::Z);
    assert_eq!((opt.pscale, opt.z_up), ([0.005, 0.01, 0.02], true));
    write_diffuse_ply(&path, &[p; 3], &tags, Vec3::new(1.0, 0.0, 0.0), &opt).unwrap();
    let f = read_particles(&path).unwrap();
    // Moved by the offset, then z-up.
    assert_eq!(f.positions, vec![[2.0, -3.0, 2.0]; 3]);
    assert_eq!(f.velocities, Some(vec![[0.0, 0.0, 1.0]; 3]));
    assert_eq!(f.ids, Some(vec![0, 1, 2]));
}
