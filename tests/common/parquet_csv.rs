//! A Parquet output read back as the CSV writer renders it, so that a test can
//! compare the two formats' outputs as text.

use std::fs::File;
use std::path::Path;

use parquet::file::reader::{FileReader, SerializedFileReader};
use parquet::record::Field;

/// A Parquet output rendered as the CSV writer renders it: shortest round-trip
/// doubles, `inf`, an empty cell for a null.
pub fn parquet_as_csv(path: &Path) -> String {
    let r = SerializedFileReader::new(File::open(path).unwrap()).unwrap();
    let names: Vec<String> = r
        .metadata()
        .file_metadata()
        .schema_descr()
        .columns()
        .iter()
        .map(|c| c.name().to_string())
        .collect();
    let mut out = names.join(",") + "\n";
    for row in r.get_row_iter(None).unwrap() {
        let row = row.unwrap();
        let cells: Vec<String> = row
            .get_column_iter()
            .map(|(_, f)| match f {
                Field::Null => String::new(),
                Field::Double(x) if x.is_infinite() => "inf".into(),
                Field::Double(x) => ryu::Buffer::new().format_finite(*x).to_string(),
                Field::Str(s) => s.clone(),
                Field::Long(i) => i.to_string(),
                other => panic!("unexpected field {other:?}"),
            })
            .collect();
        out += &(cells.join(",") + "\n");
    }
    out
}
