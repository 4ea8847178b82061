//! The validity period of the coordinator's TLS certificate, read before it serves: a certificate
//! that has expired or is not valid yet would make every worker's handshake fail with a message
//! only the worker sees, so the coordinator refuses to start on one and names the file and the
//! dates. Only the leaf certificate's `notBefore` / `notAfter` are read here (parsed by
//! `x509-parser`); everything else is left to rustls.

use std::time::{Duration, SystemTime, UNIX_EPOCH};

/// A certificate's validity period, in seconds since the Unix epoch (UTC).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Validity {
    /// `notBefore`.
    pub not_before: i64,
    /// `notAfter`.
    pub not_after: i64,
}

/// Why a certificate's dates could not be read, or do not include now.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum DatesError {
    /// The DER is not an X.509 certificate.
    #[error("not an X.509 certificate: {0}")]
    Malformed(String),
    /// `notAfter` is in the past.
    #[error("expired on {} (valid from {} to {}; now {})", date(.validity.not_after), date(.validity.not_before), date(.validity.not_after), date(*.now))]
    Expired {
        /// The certificate's dates.
        validity: Validity,
        /// The time it was checked at.
        now: i64,
    },
    /// `notBefore` is in the future.
    #[error("not valid before {} (valid from {} to {}; now {}): check the clocks", date(.validity.not_before), date(.validity.not_before), date(.validity.not_after), date(*.now))]
    NotYetValid {
        /// The certificate's dates.
        validity: Validity,
        /// The time it was checked at.
        now: i64,
    },
}

/// The validity period of the DER certificate `der`.
pub fn validity(der: &[u8]) -> Result<Validity, DatesError> {
    let (_, cert) = x509_parser::parse_x509_certificate(der)
        .map_err(|e| DatesError::Malformed(e.to_string()))?;
    let v = cert.validity();
    Ok(Validity {
        not_before: v.not_before.timestamp(),
        not_after: v.not_after.timestamp(),
    })
}

/// Whether `der` is valid at `now` (seconds since the epoch).
pub fn check_at(der: &[u8], now: i64) -> Result<Validity, DatesError> {
    let v = validity(der)?;
    if now > v.not_after {
        Err(DatesError::Expired { validity: v, now })
    } else if now < v.not_before {
        Err(DatesError::NotYetValid { validity: v, now })
    } else {
        Ok(v)
    }
}

/// Whether `der` is valid now.
pub fn check_now(der: &[u8]) -> Result<Validity, DatesError> {
    let now = SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| i64::try_from(d.as_secs()).unwrap_or(i64::MAX));
    check_at(der, now)
}

/// `YYYY-MM-DD HH:MM:SS UTC` of seconds since the epoch.
pub fn date(secs: i64) -> String {
    let offset = Duration::from_secs(secs.unsigned_abs());
    let at = if secs >= 0 {
        UNIX_EPOCH.checked_add(offset)
    } else {
        UNIX_EPOCH.checked_sub(offset)
    };
    match at {
        Some(at) => humantime::format_rfc3339_seconds(at)
            .to_string()
            .replacen('T', " ", 1)
            .replace('Z', " UTC"),
        None => format!("{secs} s since 1970"),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rustls_pki_types::CertificateDer;
    use rustls_pki_types::pem::PemObject;

    fn leaf(pem: &[u8]) -> Vec<u8> {
        CertificateDer::pem_slice_iter(pem)
            .next()
            .unwrap()
            .unwrap()
            .to_vec()
    }

    #[test]
    fn dates_are_printed_in_utc() {
        assert_eq!(date(0), "1970-01-01 00:00:00 UTC");
        assert_eq!(date(951_782_400), "2000-02-29 00:00:00 UTC");
        assert_eq!(date(4_102_444_799), "2099-12-31 23:59:59 UTC");
    }

    #[test]
    fn the_test_certificates_dates_are_read_and_checked() {
        let ws = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../tests/data/tls");
        let good = leaf(&std::fs::read(ws.join("cert.pem")).unwrap());
        let v = validity(&good).unwrap();
        // `openssl x509 -noout -dates`: Dec 13 19:28:13 2026 GMT to Nov 19 19:28:13 2126 GMT.
        assert_eq!(date(v.not_before), "2026-12-13 19:28:13 UTC");
        assert_eq!(date(v.not_after), "2126-11-19 19:28:13 UTC");
        assert!(check_at(&good, v.not_before + 1).is_ok());
        let early = check_at(&good, v.not_before - 1).unwrap_err();
        assert!(matches!(early, DatesError::NotYetValid { .. }), "{early}");
        let expired = leaf(&std::fs::read(ws.join("expired/cert.pem")).unwrap());
        let err = check_now(&expired).unwrap_err();
        assert!(
            err.to_string().starts_with("expired on 2021-01-01"),
            "{err}"
        );
        assert!(matches!(
            validity(&good[..40]),
            Err(DatesError::Malformed(_))
        ));
        assert!(validity(b"").is_err());
    }
}
