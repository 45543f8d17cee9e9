//! CSV files written through the `csv` crate.
//!
//! Column names come from plugins (task-parameter names) and users (optimizer
//! and method names), so a field may hold a comma, a quote or a line break; the
//! writer quotes such fields (RFC 4180) and leaves every other field as given,
//! and it refuses a row whose length differs from the header's.

use anyhow::Context;
use std::path::Path;

/// A CSV file built in memory and written atomically.
pub(crate) struct CsvFile {
    writer: csv::Writer<Vec<u8>>,
    columns: usize,
}

impl CsvFile {
    /// A file with this header row.
    pub(crate) fn new<S: AsRef<str>>(header: impl IntoIterator<Item = S>) -> anyhow::Result<Self> {
        let header: Vec<S> = header.into_iter().collect();
        let mut file = Self {
            writer: csv::Writer::from_writer(Vec::new()),
            columns: header.len(),
        };
        file.row(header)?;
        Ok(file)
    }

    /// Appends one row (numbers formatted by the caller, so that the text is theirs).
    pub(crate) fn row<S: AsRef<str>>(
        &mut self,
        fields: impl IntoIterator<Item = S>,
    ) -> anyhow::Result<()> {
        let fields: Vec<S> = fields.into_iter().collect();
        // Checked here: the writer would find out only after writing the fields.
        anyhow::ensure!(
            fields.len() == self.columns,
            "a CSV row of {} fields under a header of {}",
            fields.len(),
            self.columns
        );
        self.writer
            .write_record(fields.iter().map(|f| f.as_ref().as_bytes()))
            .context("cannot format a CSV row")
    }

    /// Writes the file to `path`, replacing it atomically.
    pub(crate) fn write(self, path: &Path) -> anyhow::Result<()> {
        let bytes = self
            .writer
            .into_inner()
            .map_err(|e| anyhow::anyhow!("cannot format {}: {}", path.display(), e.error()))?;
        maple_core::artifact::write_atomic(path, &bytes)
            .with_context(|| format!("cannot write {}", path.display()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_with_commas_and_quotes_round_trip_through_a_csv_reader() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("t.csv");
        let name = r#"mass, "torso" (kg)"#;
        let mut f = CsvFile::new(["task", name, "group"]).unwrap();
        f.row(["0", "1.5", "2"]).unwrap();
        f.row(["1", "2", ""]).unwrap();
        assert!(f.row(["2", "3"]).is_err(), "a short row is refused");
        f.write(&path).unwrap();
        let text = std::fs::read_to_string(&path).unwrap();
        assert_eq!(
            text, "task,\"mass, \"\"torso\"\" (kg)\",group\n0,1.5,2\n1,2,\n",
            "quoted only where needed, fields otherwise as given"
        );
        let mut reader = csv::Reader::from_path(&path).unwrap();
        assert_eq!(reader.headers().unwrap(), vec!["task", name, "group"]);
        let rows: Vec<csv::StringRecord> = reader.records().map(Result::unwrap).collect();
        assert_eq!(rows, vec![vec!["0", "1.5", "2"], vec!["1", "2", ""]]);
    }
}
