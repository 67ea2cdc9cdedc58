// A subscriber on the real lcm.jar: prints "READY", then "size N crc32 X" for each distinct message on a
// channel until COUNT were seen or TIMEOUT_S passed. Used by runtime/lcm/tests/java_subscriber.rs.
//
// lcm.jar's UDP provider has no recv_buf_size option and keeps the kernel default receive buffer
// (net.core.rmem_default, ~208 KiB), too small for a 1.5 MB burst of fragments; this program enlarges it
// through reflection on the provider's socket, as a Java user of large LCM messages has to.

import java.lang.reflect.Field;
import java.net.MulticastSocket;
import java.util.HashSet;
import java.util.List;
import java.util.Set;
import java.util.zip.CRC32;

import lcm.lcm.LCM;
import lcm.lcm.LCMDataInputStream;
import lcm.lcm.LCMSubscriber;

public class SizeSubscriber implements LCMSubscriber {
    private final Set<String> seen = new HashSet<>();

    public synchronized void messageReceived(LCM lcm, String channel, LCMDataInputStream ins) {
        try {
            byte[] data = new byte[ins.available()];
            ins.readFully(data);
            CRC32 crc = new CRC32();
            crc.update(data);
            String line = "size " + data.length + " crc32 " + crc.getValue();
            if (seen.add(line)) {
                System.out.println(line);
                System.out.flush();
            }
            notifyAll();
        } catch (java.io.IOException e) {
            System.out.println("error " + e);
        }
    }

    static void enlargeReceiveBuffer(LCM lcm, int bytes) throws Exception {
        Field providersField = LCM.class.getDeclaredField("providers");
        providersField.setAccessible(true);
        for (Object provider : (List<?>) providersField.get(lcm)) {
            Field sockField = provider.getClass().getDeclaredField("sock");
            sockField.setAccessible(true);
            ((MulticastSocket) sockField.get(provider)).setReceiveBufferSize(bytes);
        }
    }

    public static void main(String[] args) throws Exception {
        String url = args[0];
        String channel = args[1];
        int count = Integer.parseInt(args[2]);
        long timeoutMs = (long) (Double.parseDouble(args[3]) * 1000);
        LCM lcm = new LCM(url);
        enlargeReceiveBuffer(lcm, 8 << 20);
        SizeSubscriber sub = new SizeSubscriber();
        lcm.subscribe(channel, sub);
        System.out.println("READY");
        System.out.flush();
        long deadline = System.currentTimeMillis() + timeoutMs;
        synchronized (sub) {
            while (sub.seen.size() < count && System.currentTimeMillis() < deadline) {
                sub.wait(100);
            }
        }
        lcm.close();
        System.exit(sub.seen.size() >= count ? 0 : 1);
    }
}
