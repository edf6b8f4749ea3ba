//! Unit definitions (FMI 2.0 `<UnitDefinitions>`, SSP `<ssc:Units>`) and the linear conversion
//! between two units of the same dimension.
use std::collections::HashMap;

pub use fmu_types::BaseUnit;

/// Unit name -> its definition (`None` when a unit is declared without a `<BaseUnit>`).
#[derive(Debug, Clone, Default)]
pub struct UnitTable {
    units: HashMap<String, Option<BaseUnit>>,
}

impl UnitTable {
    pub fn insert(&mut self, name: String, base: Option<BaseUnit>) {
        self.units.insert(name, base);
    }

    pub fn get(&self, name: &str) -> Option<BaseUnit> {
        self.units.get(name).copied().flatten()
    }

    pub fn is_empty(&self) -> bool {
        self.units.is_empty()
    }

    /// Adds the definitions of `other` that this table does not define with a base unit.
    pub fn merge(&mut self, other: &UnitTable) {
        for (name, base) in &other.units {
            let entry = self.units.entry(name.clone()).or_insert(None);
            if entry.is_none() {
                *entry = *base;
            }
        }
    }
}

/// A conversion `target = scale * source + offset`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Linear {
    pub scale: f64,
    pub offset: f64,
}

impl Linear {
    pub const IDENTITY: Linear = Linear {
        scale: 1.0,
        offset: 0.0,
    };

    /// `self` applied after `first`.
    pub fn after(self, first: Linear) -> Linear {
        Linear {
            scale: self.scale * first.scale,
            offset: self.scale * first.offset + self.offset,
        }
    }
}

/// The conversion from a value in unit `from` (defined in `from_table`) to unit `to` (defined in
/// `to_table`); `Err` explains why there is none. A side without a unit converts as identity.
pub fn conversion(
    from: Option<&str>,
    from_table: &UnitTable,
    to: Option<&str>,
    to_table: &UnitTable,
) -> Result<Linear, String> {
    let (Some(from), Some(to)) = (from, to) else {
        return Ok(Linear::IDENTITY);
    };
    if from == to {
        return Ok(Linear::IDENTITY);
    }
    let Some(f) = from_table.get(from) else {
        return Err(format!(
            "units '{from}' and '{to}' differ and '{from}' has no <BaseUnit> definition to convert with"
        ));
    };
    let Some(t) = to_table.get(to) else {
        return Err(format!(
            "units '{from}' and '{to}' differ and '{to}' has no <BaseUnit> definition to convert with"
        ));
    };
    if f.exponents != t.exponents {
        return Err(format!(
            "units '{from}' and '{to}' have different dimensions (SI exponents kg,m,s,A,K,mol,cd,rad {:?} vs {:?})",
            f.exponents, t.exponents
        ));
    }
    Ok(Linear {
        scale: f.factor / t.factor,
        offset: (f.offset - t.offset) / t.factor,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn table() -> UnitTable {
        let mut t = UnitTable::default();
        let m = [0, 1, 0, 0, 0, 0, 0, 0];
        t.insert(
            "m".into(),
            Some(BaseUnit {
                exponents: m,
                factor: 1.0,
                offset: 0.0,
            }),
        );
        t.insert(
            "mm".into(),
            Some(BaseUnit {
                exponents: m,
                factor: 1e-3,
                offset: 0.0,
            }),
        );
        t.insert(
            "degC".into(),
            Some(BaseUnit {
                exponents: [0, 0, 0, 0, 1, 0, 0, 0],
                factor: 1.0,
                offset: 273.15,
            }),
        );
        t.insert(
            "K".into(),
            Some(BaseUnit {
                exponents: [0, 0, 0, 0, 1, 0, 0, 0],
                factor: 1.0,
                offset: 0.0,
            }),
        );
        t.insert("furlong".into(), None);
        t
    }

    #[test]
    fn converts_same_dimension() {
        let t = table();
        let c = conversion(Some("m"), &t, Some("mm"), &t).unwrap();
        assert!((c.scale - 1000.0).abs() < 1e-9 && c.offset == 0.0);
        let c = conversion(Some("degC"), &t, Some("K"), &t).unwrap();
        assert_eq!((c.scale, c.offset), (1.0, 273.15));
    }

    #[test]
    fn refuses_other_dimension_or_undefined() {
        let t = table();
        assert!(conversion(Some("m"), &t, Some("K"), &t)
            .unwrap_err()
            .contains("different dimensions"));
        assert!(conversion(Some("m"), &t, Some("furlong"), &t)
            .unwrap_err()
            .contains("'furlong' has no <BaseUnit>"));
        assert_eq!(
            conversion(None, &t, Some("m"), &t).unwrap(),
            Linear::IDENTITY
        );
    }
}
