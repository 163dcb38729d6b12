//! The displacement-field CSV (DESIGN §8): `s_m,t_m,u_s_m,u_t_m,u_n_m`, one row per node
//! of a regular grid, s varying fastest.

use std::path::Path;

use super::{DisplacementField, SceneError};

/// The exact header line of a displacement-field CSV.
pub const DISPLACEMENT_CSV_HEADER: &str = "s_m,t_m,u_s_m,u_t_m,u_n_m";

/// Column names of the displacement-field CSV, in order.
const CSV_COLUMNS: [&str; 5] = ["s_m", "t_m", "u_s_m", "u_t_m", "u_n_m"];

impl DisplacementField {
    /// Reads a displacement-field CSV; errors name the file, line and column.
    pub fn load(path: impl AsRef<Path>) -> Result<Self, SceneError> {
        let path = path.as_ref();
        let text =
            std::fs::read_to_string(path).map_err(|source| SceneError::Io { path: path.to_path_buf(), source })?;
        Self::from_csv_str(&text, &path.display().to_string())
    }

    /// Writes the field as CSV to `path`.
    pub fn save(&self, path: impl AsRef<Path>) -> Result<(), SceneError> {
        let path = path.as_ref();
        std::fs::write(path, self.to_csv_string()).map_err(|source| SceneError::Io { path: path.to_path_buf(), source })
    }

    /// The CSV text: the header, then one row per node, s varying fastest. Numbers are
    /// written in Rust's shortest round-trip form, so reading them back is exact.
    pub fn to_csv_string(&self) -> String {
        use std::fmt::Write as _;
        let mut out = String::with_capacity(64 * self.nx() * self.ny() + 32);
        out.push_str(DISPLACEMENT_CSV_HEADER);
        out.push('\n');
        for j in 0..self.ny() {
            let t = self.node_t(j);
            for i in 0..self.nx() {
                let [us, ut, un] = self.node(i, j);
                // Writing to a String cannot fail.
                let _ = writeln!(out, "{},{},{},{},{}", self.node_s(i), t, us, ut, un);
            }
        }
        out
    }

    /// Parses CSV text (see [`DISPLACEMENT_CSV_HEADER`]); the grid size is inferred from
    /// the s and t columns, which must form a complete regular grid starting at (0, 0)
    /// with s varying fastest. Blank lines are skipped. `origin_name` prefixes errors.
    ///
    /// ```
    /// use selvedge_types::scene::DisplacementField;
    /// let text = "s_m,t_m,u_s_m,u_t_m,u_n_m\n0,0,0,0,0\n1,0,0,0,0\n0,2,0,0,0.02\n1,2,0,0,0.04\n";
    /// let u = DisplacementField::from_csv_str(text, "press.csv")?;
    /// assert_eq!((u.nx(), u.ny()), (2, 2));
    /// assert!((u.sample(0.5, 1.0)[2] - 0.015).abs() < 1e-12); // bilinear between nodes
    /// let bad = DisplacementField::from_csv_str("s_m,t_m,u_s_m,u_t_m,u_n_m\n0,0,0,0,x\n", "bad.csv");
    /// assert!(bad.unwrap_err().to_string().contains("bad.csv"));
    /// # Ok::<(), selvedge_types::scene::SceneError>(())
    /// ```
    pub fn from_csv_str(text: &str, origin_name: &str) -> Result<Self, SceneError> {
        let o = origin_name;
        let mut lines = text.lines().enumerate().map(|(k, l)| (k + 1, l.trim_end_matches('\r')));
        let header_line = read_header(&mut lines, o)?;
        let rows = read_rows(lines, o)?;
        if rows.is_empty() {
            return Err(SceneError::csv(o, header_line, None, "no data rows after the header"));
        }
        let grid = infer_grid(&rows, o)?;
        fill_grid(grid, &rows, o)
    }
}

/// One data row: its 1-based line number and the five values.
type Row = (usize, [f64; 5]);

/// The grid a CSV's rows describe.
#[derive(Debug, Clone, Copy)]
struct Grid {
    nx: usize,
    ny: usize,
    width: f64,
    height: f64,
}

/// Skips blank lines to the header and checks it is exactly [`DISPLACEMENT_CSV_HEADER`]
/// (a byte-order mark allowed); returns its line number.
fn read_header<'a>(lines: &mut impl Iterator<Item = (usize, &'a str)>, o: &str) -> Result<usize, SceneError> {
    let (line, text) = lines.find(|(_, l)| !l.trim().is_empty()).ok_or_else(|| {
        SceneError::csv(o, 1, None, format!("empty file: expected header `{DISPLACEMENT_CSV_HEADER}`"))
    })?;
    let names: Vec<&str> = text.trim_start_matches('\u{feff}').split(',').map(str::trim).collect();
    if names != CSV_COLUMNS {
        let problem = match CSV_COLUMNS.iter().find(|c| !names.contains(c)) {
            Some(missing) => format!("missing column `{missing}`"),
            None => "columns out of order or extra columns".to_string(),
        };
        return Err(SceneError::csv(
            o,
            line,
            None,
            format!("header must be exactly `{DISPLACEMENT_CSV_HEADER}` ({problem}; found `{text}`)"),
        ));
    }
    Ok(line)
}

/// Every non-blank line after the header as five finite numbers.
fn read_rows<'a>(lines: impl Iterator<Item = (usize, &'a str)>, o: &str) -> Result<Vec<Row>, SceneError> {
    let mut rows = Vec::new();
    for (n, l) in lines.filter(|(_, l)| !l.trim().is_empty()) {
        let fields: Vec<&str> = l.split(',').collect();
        if fields.len() != 5 {
            return Err(SceneError::csv(o, n, None, format!("expected 5 columns, found {}", fields.len())));
        }
        let mut row = [0.0; 5];
        for (c, f) in fields.iter().enumerate() {
            let f = f.trim();
            let v: f64 =
                f.parse().map_err(|_| SceneError::csv(o, n, Some(CSV_COLUMNS[c]), format!("not a number: `{f}`")))?;
            if !v.is_finite() {
                return Err(SceneError::csv(o, n, Some(CSV_COLUMNS[c]), format!("value must be finite (found {f})")));
            }
            row[c] = v;
        }
        rows.push((n, row));
    }
    Ok(rows)
}

/// The grid size and extent: the first grid row is the run of rows sharing the first
/// row's t, which must be at (0, 0); the last row is the far corner.
fn infer_grid(rows: &[Row], o: &str) -> Result<Grid, SceneError> {
    let (first_line, first) = rows[0];
    if first[0] != 0.0 || first[1] != 0.0 {
        return Err(SceneError::csv(
            o,
            first_line,
            Some(if first[0] != 0.0 { "s_m" } else { "t_m" }),
            format!("the first node must be (s, t) = (0, 0), found ({}, {})", first[0], first[1]),
        ));
    }
    let nx = rows.iter().take_while(|(_, r)| r[1] == first[1]).count();
    if nx < 2 {
        return Err(SceneError::csv(
            o,
            rows.get(1).map_or(first_line, |r| r.0),
            Some("t_m"),
            "the grid needs at least 2 nodes along s (t changes after the first row)",
        ));
    }
    let (last_line, last) = rows[rows.len() - 1];
    if !rows.len().is_multiple_of(nx) {
        return Err(SceneError::csv(
            o,
            last_line,
            None,
            format!(
                "ragged grid: {} rows is not a multiple of the {nx} nodes in the first grid row (t = 0)",
                rows.len()
            ),
        ));
    }
    let ny = rows.len() / nx;
    if ny < 2 {
        return Err(SceneError::csv(o, last_line, Some("t_m"), "the grid needs at least 2 nodes along t"));
    }
    let (width, height) = (rows[nx - 1].1[0], last[1]);
    if width <= 0.0 {
        let message = format!("grid width must be positive (found {width})");
        return Err(SceneError::csv(o, rows[nx - 1].0, Some("s_m"), message));
    }
    if height <= 0.0 {
        return Err(SceneError::csv(
            o,
            last_line,
            Some("t_m"),
            format!("grid height must be positive (found {height})"),
        ));
    }
    Ok(Grid { nx, ny, width, height })
}

/// The field of `grid` with every row's values, checking that each row sits at its node
/// (to a thousandth of a cell).
fn fill_grid(grid: Grid, rows: &[Row], o: &str) -> Result<DisplacementField, SceneError> {
    let Grid { nx, ny, width, height } = grid;
    let tol = [1e-3 * width / (nx - 1) as f64, 1e-3 * height / (ny - 1) as f64];
    let mut field = DisplacementField::zeros(nx, ny, width, height)
        .map_err(|e| SceneError::csv(o, rows[0].0, None, e.to_string()))?;
    for (k, (n, r)) in rows.iter().enumerate() {
        let (i, j) = (k % nx, k / nx);
        let expected = [field.node_s(i), field.node_t(j)];
        for (axis, column) in [(0, "s_m"), (1, "t_m")] {
            if (r[axis] - expected[axis]).abs() > tol[axis] {
                let name = if axis == 0 { "s" } else { "t" };
                return Err(SceneError::csv(
                    o,
                    *n,
                    Some(column),
                    format!(
                        "irregular or ragged grid: node ({i}, {j}) of a {nx}x{ny} grid should have {name} = {}, found {}",
                        expected[axis], r[axis]
                    ),
                ));
            }
        }
        field.set_node(i, j, [r[2], r[3], r[4]]);
    }
    Ok(field)
}
