//! Certificates made at run time for TLS tests (feature `test-support`).

use crate::client::ClientTls;
use crate::server::TlsIdentity;

/// A fresh CA and a server certificate it signed, for `localhost` and `127.0.0.1`.
pub struct TestCertificates {
    /// The CA certificate (PEM), what clients trust.
    pub ca_pem: String,
    /// The server certificate (PEM).
    pub cert_pem: String,
    /// The server's private key (PEM).
    pub key_pem: String,
}

impl TestCertificates {
    /// Makes them (ECDSA P-256).
    pub fn new() -> Self {
        use rcgen::{BasicConstraints, CertificateParams, IsCa, Issuer, KeyPair, KeyUsagePurpose};
        let mut ca = CertificateParams::new(Vec::<String>::new()).expect("no names to check");
        ca.is_ca = IsCa::Ca(BasicConstraints::Unconstrained);
        ca.key_usages = vec![KeyUsagePurpose::KeyCertSign, KeyUsagePurpose::CrlSign];
        ca.distinguished_name
            .push(rcgen::DnType::CommonName, "foundobj test CA");
        let ca_key = KeyPair::generate().expect("a P-256 key");
        let ca_cert = ca.self_signed(&ca_key).expect("a self-signed CA");
        let issuer = Issuer::new(ca, ca_key);
        let leaf = CertificateParams::new(vec!["localhost".to_string(), "127.0.0.1".to_string()])
            .expect("valid names");
        let leaf_key = KeyPair::generate().expect("a P-256 key");
        let leaf_cert = leaf
            .signed_by(&leaf_key, &issuer)
            .expect("a signed certificate");
        TestCertificates {
            ca_pem: ca_cert.pem(),
            cert_pem: leaf_cert.pem(),
            key_pem: leaf_key.serialize_pem(),
        }
    }

    /// The server side.
    pub fn identity(&self) -> TlsIdentity {
        TlsIdentity::from_pem(self.cert_pem.clone(), self.key_pem.clone())
    }

    /// A client that trusts the CA (and checks for `domain`, default the address's host).
    pub fn client(&self, domain: Option<&str>) -> ClientTls {
        ClientTls::from_pem(self.ca_pem.clone(), domain.map(str::to_string))
    }
}

impl Default for TestCertificates {
    fn default() -> Self {
        TestCertificates::new()
    }
}
