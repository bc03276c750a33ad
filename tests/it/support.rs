//! Helpers shared by the test modules.

use rand::Rng;

/// One random corruption of the data rows of a CSV file: a field replaced by one of
/// `junk`, a row dropped, duplicated or swapped with another, or the file cut in the
/// middle of a row. `rows` must not be empty.
pub fn corrupt_rows(rows: &mut Vec<String>, rng: &mut impl Rng, junk: &[&str]) {
    let i = rng.random_range(0..rows.len());
    match rng.random_range(0..5) {
        0 => {
            let mut fields: Vec<String> = rows[i].split(',').map(str::to_owned).collect();
            let f = rng.random_range(0..fields.len());
            fields[f] = junk[rng.random_range(0..junk.len())].to_owned();
            rows[i] = fields.join(",");
        }
        1 => {
            rows.remove(i);
        }
        2 => {
            let r = rows[i].clone();
            rows.insert(i, r);
        }
        3 => {
            let j = rng.random_range(0..rows.len());
            rows.swap(i, j);
        }
        _ => {
            rows.truncate(i + 1);
            let cut = rng.random_range(0..rows[i].len());
            rows[i].truncate(cut);
        }
    }
}
